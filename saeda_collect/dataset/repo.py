"""Create and open dataset repositories; read and write their root attributes.

A dataset is an Icechunk repository on the local disk. Every change is made in
one writable Icechunk session and lands as ONE commit on `main`, so a process
killed half-way leaves the previous commit as it was. A version is a tag.
"""

from __future__ import annotations

import copy
import re
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import icechunk
import zarr

from saeda_collect import __version__
from saeda_collect.dataset import layout
from saeda_collect.errors import DatasetError
from saeda_collect.locks import exclusive
from saeda_collect.outputs import check_writable
from saeda_collect.tasks import get_task
from saeda_collect.validation import check_schema_version, schema_version, validate
from saeda_collect.windows import WindowParams

# Icechunk warns on every open that local storage is not for concurrent writers; we have one.
icechunk.set_logs_filter("error")


@dataclass(frozen=True)
class SplitParams:
    """How windows are split: seeded, stratified by class, by session or by time block."""

    seed: int = 0
    train: float = 0.7
    val: float = 0.15
    test: float = 0.15
    n_blocks: int = 10  # blocks per session where a class has fewer than 3 sessions
    min_sessions: int = 3

    def __post_init__(self) -> None:
        if abs(self.train + self.val + self.test - 1.0) > 1e-6 or min(self.train, self.val, self.test) < 0:
            raise DatasetError(f"split fractions {self.train}/{self.val}/{self.test} must be >= 0 and sum to 1")


def now_iso() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def _storage(path: Path) -> icechunk.Storage:
    return icechunk.local_filesystem_storage(str(path.resolve()))


def open_repository(path: str | Path) -> icechunk.Repository:
    path = Path(path)
    if not (path / "refs").is_dir():
        raise DatasetError(f"{path}: not a dataset repository; create one with `saeda dataset init {path} --task TASK`")
    try:
        return icechunk.Repository.open(_storage(path))
    except icechunk.IcechunkError as err:
        raise DatasetError(f"{path}: cannot open the dataset repository: {str(err).splitlines()[0]}") from None


def create_repository(path: str | Path) -> icechunk.Repository:
    """A new, empty Icechunk repository at `path` (which must not exist or be empty)."""
    path = Path(path)
    if path.exists() and any(path.iterdir()):
        raise DatasetError(f"{path}: already exists and is not empty; choose a new dataset path")
    check_writable(path if path.exists() else path.parent)  # Icechunk panics (206 lines) on a read-only folder
    return icechunk.Repository.create(_storage(path))


def init_dataset(
    path: str | Path, task: str, *, window_params: WindowParams = WindowParams(), split_params: SplitParams = SplitParams()
) -> None:
    """Create an empty dataset for `task` at `path` (which must not exist or be empty)."""
    doc = {
        "schema": layout.SCHEMA_ID,
        "schema_version": schema_version(layout.SCHEMA_NAME),
        "saeda_version": __version__,
        "task": get_task(task).name,
        "created_at": now_iso(),
        "window_params": window_params.to_dict(),
        "split_params": asdict(split_params),
        "sessions": {},
        "splits": {"modes": {}, "dropped_windows": 0, "windows": {}},
        "stats": {},
        "stats_key": "",
        "release": None,
    }
    validate(doc, layout.SCHEMA_NAME, str(path))
    session = create_repository(path).writable_session(layout.BRANCH)
    root = zarr.open_group(session.store, mode="w", attributes=doc)
    root.create_group(layout.SESSIONS)
    session.commit(f"init dataset for task {task}")


@contextmanager
def writing(path: str | Path, message: str) -> Iterator[zarr.Group]:
    """Yield main's root group for writing; commit everything as ONE commit on a clean exit.

    On an exception nothing is committed. A commit with no change is skipped. Writers
    take turns (`locks.exclusive`): each one reads the head the previous one committed.
    """
    with exclusive(path):
        repo = open_repository(path)
        session = repo.writable_session(layout.BRANCH)
        yield zarr.open_group(session.store, mode="r+")
        if session.has_uncommitted_changes:
            session.commit(message)


def open_root(path: str | Path, version: str | None = None) -> zarr.Group:
    """The root group of `version` (a tag), or of main's head, read only."""
    return open_snapshot(path, version)[0]


def open_snapshot(path: str | Path, version: str | None = None) -> tuple[zarr.Group, str]:
    """The root group of `version` (a tag) or of main's head, read only, and its snapshot id
    (what a cache of anything derived from it is keyed by)."""
    repo = open_repository(path)
    if version is not None and version not in repo.list_tags():
        known = ", ".join(sorted(repo.list_tags())) or "none yet"
        raise DatasetError(f"{path}: no version {version!r}; versions: {known}")
    session = repo.readonly_session(tag=version) if version else repo.readonly_session(branch=layout.BRANCH)
    return zarr.open_group(session.store, mode="r"), str(session.snapshot_id)


def read_attrs(group: zarr.Group, source: str) -> dict[str, Any]:
    """Root or session-group attributes, checked for schema version and validated."""
    doc = copy.deepcopy(dict(group.attrs))
    if doc.get("schema") not in (layout.SCHEMA_ID, layout.SESSION_SCHEMA_ID):
        raise DatasetError(f"{source}: attribute schema is {doc.get('schema')!r}, expected {layout.SCHEMA_ID!r}")
    check_schema_version(layout.SCHEMA_NAME, doc.get("schema_version", "0"), source)
    validate(doc, layout.SCHEMA_NAME, source)
    return doc


def write_attrs(group: zarr.Group, doc: dict[str, Any], source: str) -> None:
    validate(doc, layout.SCHEMA_NAME, source)
    # zarr keeps the dict it is given and clears it on the next put: hand it a copy.
    group.attrs.put(copy.deepcopy(doc))


def check_version_name(version: str) -> str:
    if not re.match(layout.VERSION_PATTERN, version):
        raise DatasetError(f"version {version!r} is not MAJOR.MINOR.PATCH (for example 1.0.0)")
    return version


def session_ids(root: zarr.Group) -> list[str]:
    return sorted(read_attrs(root, "dataset")["sessions"])
