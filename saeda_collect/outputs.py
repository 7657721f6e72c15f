"""Output files appear whole or not at all: written under a temporary name, renamed when complete.

A kill or a full disk mid-write leaves only a hidden `.NAME.PID.partial` file beside
the output (removed on any exception we see), never a partial file under the final
name that a re-run would refuse or a reader would trust.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from saeda_collect.errors import ConfigError, DiskError


def refuse_existing(path: Path, force: bool = False) -> None:
    """One-line error if `path` exists and `force` was not given."""
    if path.exists() and not force:
        raise ConfigError(f"{path}: already exists; pass --force to replace it, or choose another name")


@contextlib.contextmanager
def written_whole(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside `path`; on a clean exit rename it to `path`."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.partial")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def check_writable(folder: Path) -> None:
    """One-line DiskError unless a file can be created in `folder` (read-only, missing, full)."""
    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".saeda-probe-"):
            pass
    except OSError as err:
        raise DiskError(f"{folder}: cannot write there ({err.strerror or err}); pick a writable folder") from None
