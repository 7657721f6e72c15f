"""saeda_collect: the lab side of saeda (rig, sessions, windows, labels, datasets, review)."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("saeda")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

from saeda_collect.bounded_codecs import use_bounded_codecs  # noqa: E402 - after __version__, which it does not need

use_bounded_codecs()  # every zarr read in saeda refuses a chunk declaring more than its shape holds
