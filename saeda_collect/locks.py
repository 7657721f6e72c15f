"""One writer at a time on a local dataset or session folder, across processes.

Icechunk's local storage is not safe for concurrent commits (two `dataset add` at once
both said "added" and main kept one session), and a session folder's labels are read,
changed and written back. Writers hold an exclusive `flock` on a lock file inside the
folder for the whole read-modify-write; others wait for it (polling, so a wait can
give up with a one-line error). Re-entrant within a process: `tag` holds it around a
commit that takes it again.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import time
from collections.abc import Iterator
from pathlib import Path

from saeda_collect.errors import SaedaError

LOCK_FILE = ".saeda-write.lock"
WAIT_S = 600.0  # a writer holding a dataset longer than this is stuck, not busy
_POLL_S = (0.01, 0.5)  # first and longest pause between tries
_held: dict[Path, int] = {}  # folder -> depth, for re-entry within this process


@contextlib.contextmanager
def exclusive(folder: str | Path, wait_s: float = WAIT_S) -> Iterator[None]:
    """Hold `folder`'s write lock for the block, waiting up to `wait_s` for another writer."""
    folder = Path(folder).resolve()
    if folder in _held:
        _held[folder] += 1
        try:
            yield
        finally:
            _held[folder] -= 1
        return
    fd = os.open(folder / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        _acquire(fd, folder, wait_s)
        _held[folder] = 1
        try:
            yield
        finally:
            del _held[folder]
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


def _acquire(fd: int, folder: Path, wait_s: float) -> None:
    deadline, pause = time.monotonic() + wait_s, _POLL_S[0]
    while True:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return
        except BlockingIOError as err:
            if time.monotonic() > deadline:
                raise SaedaError(
                    f"{folder}: another process has been writing for over {wait_s:.0f} s; try again when it has finished"
                ) from err
            time.sleep(pause)
            pause = min(pause * 2, _POLL_S[1])
