"""A session folder holds its own files: nothing reads or writes through a link inside it.

A session whose `lidar/frames` was a symbolic link to another session's folder made
`repair` truncate that other session. Every reader and writer of a session folder
(`Session`, `repair`, the label store through `Session`) refuses a folder holding a
link, before touching anything; the folder itself may be reached through a link.
"""

from __future__ import annotations

import os
from pathlib import Path

from saeda_collect.errors import SessionError


def refuse_links(folder: Path) -> None:
    """Raise SessionError naming the first symbolic link inside `folder`."""
    for root, dirs, files in os.walk(folder):  # a linked folder is listed here, never entered
        for name in sorted(dirs + files):
            entry = Path(root) / name
            if entry.is_symlink():
                raise SessionError(
                    f"{folder}: {entry.relative_to(folder)} is a symbolic link (to {os.readlink(entry)}); "
                    "a session folder must hold its own files, so saeda neither reads nor writes through it"
                )
