"""Outputs appear whole or not at all, and writes are refused up front where they cannot succeed.

Every output is written under a temporary name beside it (`partial_path`: hidden, unique,
ending in `.partial`), then renamed into place with one `os.replace` when complete. A kill
or a full disk mid-write leaves only that temporary file or folder (removed on any
exception we see; `session repair` removes those of a killed capture), never a partial
output under the final name that a re-run would refuse or a reader would trust. A rename
that fails keeps the finished output under its temporary name and says where. One
mechanism, three forms:
- `write_file`: bytes as a file (the session writer's chunks, on the capture hot path);
- `written_whole`: a file the caller writes (or a folder it builds) at the temporary path;
- `whole_folder`: a folder made now, so an unwritable place fails before the work.

Nothing is fsynced: whole-or-absent holds across a kill of the process, which is what
these outputs meet (a power cut may lose the last renames).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import uuid
from collections.abc import Iterator
from pathlib import Path

from saeda_collect.errors import ConfigError, DiskError


def refuse_existing(path: Path, force: bool = False) -> None:
    """One-line error if `path` exists and `force` was not given."""
    if path.exists() and not force:
        raise ConfigError(f"{path}: already exists; pass --force to replace it, or choose another name")


def partial_path(path: str) -> str:
    """The temporary name beside `path` that its output is written under."""
    folder, name = os.path.split(path)
    return os.path.join(folder, f".{name}.{uuid.uuid4().hex}.partial")


@contextlib.contextmanager
def _replaced_when_done(tmp: str, path: str) -> Iterator[None]:
    """Rename `tmp` to `path` once the block completes; remove `tmp` if the block fails."""
    try:
        yield
    except BaseException:
        _discard(tmp)
        raise
    _settle(tmp, path)


def _settle(tmp: str, path: str) -> None:
    try:
        os.replace(tmp, path)  # onto an empty folder too
    except OSError as err:
        raise DiskError(f"{path}: the finished output could not be renamed there ({err.strerror or err}); it is kept in {tmp}") from err


def _discard(tmp: str) -> None:
    # Best effort: the error that stopped the write is the one to raise, not a cleanup's
    # (unlinking nothing in a read-only folder fails too).
    if os.path.isdir(tmp):
        shutil.rmtree(tmp, ignore_errors=True)
    else:
        with contextlib.suppress(OSError):
            os.unlink(tmp)


# Created exclusively: a temporary name is never shared. O_BINARY matters on Windows only.
_CREATE_FLAGS = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0) | getattr(os, "O_CLOEXEC", 0)


def write_file(path: str | os.PathLike[str], data: bytes) -> None:
    """Write `data` as the file `path`, whole or absent whenever the process dies; missing
    folders on the way are made (a new chunk's folder or two)."""
    path = os.fspath(path)
    tmp = partial_path(path)
    try:  # `_replaced_when_done` spelt out: this runs for every chunk a capture stores
        fd = _create(tmp)
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view) :]
        finally:
            os.close(fd)
    except BaseException:
        _discard(tmp)
        raise
    _settle(tmp, path)


def _create(path: str) -> int:
    """Open a new file for writing, making its folders first if they are missing."""
    try:
        return os.open(path, _CREATE_FLAGS, 0o666)
    except FileNotFoundError:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        return os.open(path, _CREATE_FLAGS, 0o666)


@contextlib.contextmanager
def written_whole(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside `path` (write a file or build a folder there); on a
    clean exit it is renamed to `path` (onto an empty folder too), else removed."""
    tmp = partial_path(os.fspath(path))
    with _replaced_when_done(tmp, os.fspath(path)):
        yield Path(tmp)


@contextlib.contextmanager
def whole_folder(path: str | Path, *, option: str = "") -> Iterator[Path]:
    """Yield a new empty folder beside `path` (its parents made), made now so that an
    unwritable place fails before the work that fills it, not after; renamed to `path`
    (onto an empty folder too) when the block completes, removed if it fails. `option`:
    the command-line option that named `path` ("--out"), for the errors."""
    path = Path(path)
    tmp = partial_path(os.fspath(path))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        os.mkdir(tmp)
    except OSError as err:
        raise DiskError(
            f"{_named(path, option)}: cannot create a folder in {path.parent} ({err.strerror or err}); pick a writable place"
        ) from err
    with _replaced_when_done(tmp, os.fspath(path)):
        yield Path(tmp)


def check_writable(folder: Path, *, create: bool = False, option: str = "") -> None:
    """One-line DiskError unless a file can be created in `folder` (read-only, missing, full);
    `create` makes the folder first, parents included; `option` as for `whole_folder`."""
    try:
        if create:
            folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".saeda-probe-"):
            pass
    except OSError as err:
        raise DiskError(f"{_named(folder, option)}: not writable ({err.strerror or err}); pick a folder you can write to") from err


def check_free_space(out: Path, what: str, need: int, counted: str, *, option: str = "") -> None:
    """One-line DiskError before writing `out` (`what`: "the export") when the filesystem
    it goes to has less than `need` bytes free (`counted`: what they are): for writers that
    cannot fail cleanly on a disk that fills mid-write. `option` as for `whole_folder`."""
    folder = next(p for p in (out, *out.parents) if p.exists())  # `out` itself, or where it will be made
    free = shutil.disk_usage(folder).free
    if free < need:
        raise DiskError(
            f"{_named(out, option)}: {what} needs up to {need / 1e6:.1f} MB ({counted}) and {folder} has {free / 1e6:.1f} MB free; "
            "free some space or write elsewhere"
        )


def _named(path: str | Path, option: str) -> str:
    return f"{option} {path}" if option else str(path)
