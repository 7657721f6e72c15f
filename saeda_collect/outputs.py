"""Outputs appear whole or not at all: written under a temporary name, renamed when complete.

A kill or a full disk mid-write leaves only a hidden `.NAME.PID.partial` file or folder
beside the output (removed on any exception we see), never a partial output under the
final name that a re-run would refuse or a reader would trust.
"""

from __future__ import annotations

import contextlib
import os
import shutil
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
    """Yield a temporary path beside `path` (write a file or build a folder there); on a
    clean exit rename it to `path` (onto an empty folder too), else remove it."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.partial")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:  # only what exists: unlinking nothing on a read-only folder would hide the first error
        if tmp.is_dir():
            shutil.rmtree(tmp, ignore_errors=True)
        elif tmp.exists():
            tmp.unlink()


def check_free_space(out: Path, what: str, need: int, counted: str) -> None:
    """One-line DiskError before writing `out` (`what`: "the export") when its folder has
    less than `need` bytes free (`counted`: what they are): for writers that cannot fail
    cleanly on a disk that fills mid-write."""
    folder = out.parent if out.parent.exists() else Path.cwd()
    free = shutil.disk_usage(folder).free
    if free < need:
        raise DiskError(f"{out}: {what} needs up to {need / 1e6:.1f} MB ({counted}) and {folder} has {free / 1e6:.1f} MB free")


def check_writable(folder: Path, *, create: bool = False) -> None:
    """One-line DiskError unless a file can be created in `folder` (read-only, missing, full);
    `create` makes the folder first, parents included."""
    try:
        if create:
            folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".saeda-probe-"):
            pass
    except OSError as err:
        raise DiskError(f"{folder}: cannot write there ({err.strerror or err}); pick a writable folder") from err
