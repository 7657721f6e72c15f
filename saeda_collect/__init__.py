"""saeda_collect: the lab side of saeda (rig, sessions, windows, labels, datasets, review)."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("saeda")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"
