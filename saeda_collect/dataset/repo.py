"""Create and open dataset repositories; read and write their root attributes.

A dataset is an Icechunk repository in a local folder or under an S3 prefix
(storage.py). Every change is made in one writable Icechunk session and lands as
ONE commit on `main`, so a process killed half-way leaves the previous commit as
it was. A version is a tag.

Concurrent writers: a change is a function of main's head (`commit_change`). Where
another writer committed first (S3: Icechunk's conditional commit fails), the
change runs again on the new head, after a random backoff, so changes to
different sessions or windows all land. Bulk data (a session's arrays) is written
once, into a fork, and merged into each try (`new_fork`): only the small
attributes are recomputed.
"""

from __future__ import annotations

import copy
import functools
import random
import re
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal, TypeVar

import icechunk
import zarr

from saeda_collect import __version__
from saeda_collect.bounded_codecs import use_bounded_codecs
from saeda_collect.dataset import layout
from saeda_collect.dataset.storage import Location, location, storage_errors
from saeda_collect.errors import DatasetError
from saeda_collect.labels.mixed import LABEL_POLICY
from saeda_collect.outputs import check_writable
from saeda_collect.records.dataset import DatasetRecord, SplitSummary, WindowParams
from saeda_collect.tasks import get_task
from saeda_collect.validation import schema_version, validate

# Icechunk warns on every open that local storage is not for concurrent writers: ours take turns.
icechunk.set_logs_filter("error")
COMMIT_TRIES = 50  # a writer that lost this many races in a row reports it instead of spinning
CREATE_TRIES = 5  # an S3 repository being created by another init appears within these
_BACKOFF_S = (0.05, 2.0)  # first and longest pause between tries (random up to the doubling bound)

T = TypeVar("T")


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
    return datetime.now(UTC).isoformat(timespec="seconds")


def open_repository(path: str | Path | Location) -> icechunk.Repository:
    """The repository at `path`; its arrays decode through the bounded codecs only."""
    use_bounded_codecs()
    where = location(path)
    if not where.holds_repository():
        raise DatasetError(f"{where}: not a dataset repository; create one with `saeda dataset init {where} --task TASK`")
    with storage_errors(str(where)):
        storage = where.storage
        return where.answered(lambda: icechunk.Repository.open(storage, config=where.config()))


def create_repository(path: str | Path | Location) -> icechunk.Repository:
    """A new, empty Icechunk repository at `path` (which must not exist or be empty)."""
    where = location(path)
    if where.is_s3:
        return _s3_repository(where)
    local = where.path
    if local.exists() and any(local.iterdir()):
        raise DatasetError(f"{local}: already exists and is not empty; choose a new dataset path")
    # Icechunk panics (206 lines) on a read-only folder; the folders above are made, as `capture --out` does
    check_writable(local if local.exists() else local.parent, create=True)
    with storage_errors(str(where)):
        return icechunk.Repository.create(where.storage, config=where.config())


def _s3_repository(where: Location) -> icechunk.Repository:
    """A new repository under an S3 prefix, or the empty one there. Icechunk creates only in
    a clean prefix, conditionally: where another init is creating one at the same moment
    ("repositories can only be created in clean prefixes", "config was updated by other
    session"), its repository is used once it is there, so the commit race decides."""
    attempt = 1
    while not where.holds_repository():
        try:
            with storage_errors(str(where)):
                return where.answered(functools.partial(icechunk.Repository.create, where.storage, config=where.config()))
        except DatasetError:
            if attempt >= CREATE_TRIES:
                raise
        time.sleep(random.uniform(0, _BACKOFF_S[0] * 2**attempt))
        attempt += 1
    return _empty_repository(where)


def _empty_repository(where: Location) -> icechunk.Repository:
    """The repository at `where` if a killed init or import left it empty (Icechunk's first
    commit only), so that running it again completes; a dataset there is refused."""
    repo = open_repository(where)
    if len(list(repo.ancestry(branch=layout.BRANCH))) > 1:
        raise DatasetError(f"{where}: already holds a dataset; choose a new prefix")
    return repo


def init_dataset(
    path: str | Path, task: str, *, window_params: WindowParams = WindowParams(), split_params: SplitParams = SplitParams()
) -> None:
    """Create an empty dataset for `task` at `path` (which must not exist or be empty)."""
    record = DatasetRecord(
        schema_version=schema_version(layout.SCHEMA_NAME),
        saeda_version=__version__,
        task=get_task(task).name,
        created_at=now_iso(),
        window_params=window_params,
        split_params=asdict(split_params),
        sessions={},
        splits=SplitSummary(),
        stats={},
        stats_key="",
        release=None,
        label_policy=LABEL_POLICY,
    )
    doc = record.to_json()
    validate(doc, layout.SCHEMA_NAME, str(path))
    session = create_repository(path).writable_session(layout.BRANCH)
    # Concurrent inits of one S3 prefix share its repository (an empty one is reused): the
    # first commit wins, every other is refused, so one init's settings are the dataset's.
    taken = DatasetError(f"{path}: another `dataset init` created a dataset there first; nothing of this one was stored")
    try:
        root = zarr.open_group(session.store, mode="w-", attributes=doc)
    except (zarr.errors.ContainsGroupError, FileExistsError) as err:  # zarr raises either, by where it looked
        raise taken from err
    root.create_group(layout.SESSIONS)
    try:
        session.commit(f"init dataset for task {task}")
    except icechunk.ConflictError as err:
        raise taken from err


@dataclass
class Draft:
    """One try at a change: main's head, writable."""

    session: icechunk.Session
    root: zarr.Group

    def include(self, fork: icechunk.ForkSession) -> None:
        """Add what was written into `fork` (new arrays) to this try."""
        self.session.merge(fork)


def new_fork(repo: icechunk.Repository) -> icechunk.ForkSession:
    """A session to write bulk data into once, outside the writers' turn; a Draft includes it.
    Only new nodes may be written into it: merging it into a newer head overwrites theirs."""
    return repo.writable_session(layout.BRANCH).fork()


def commit_change(path: str | Path | Location, message: str, change: Callable[[Draft], T]) -> tuple[T, str | None]:
    """Apply `change` to main's head and commit it as ONE commit; returns its result and the
    new snapshot id (None: the change changed nothing, so nothing was committed).

    `change` re-reads what it depends on from the draft: where another writer committed
    first it runs again on their head. An exception commits nothing.
    """
    where = location(path)
    with where.writers():
        repo = open_repository(where)
        for attempt in range(COMMIT_TRIES):
            session = repo.writable_session(layout.BRANCH)
            result = change(Draft(session, _root_group(session.store, "r+", where)))
            if not session.has_uncommitted_changes:
                return result, None
            try:
                return result, session.commit(message)
            except icechunk.ConflictError:
                time.sleep(random.uniform(0, min(_BACKOFF_S[0] * 2**attempt, _BACKOFF_S[1])))
    raise DatasetError(
        f"{where}: other writers committed first {COMMIT_TRIES} times in a row; nothing of this command was applied, run it again"
    )


def open_root(path: str | Path | Location, version: str | None = None) -> zarr.Group:
    """The root group of `version` (a tag), or of main's head, read only."""
    return open_snapshot(path, version)[0]


def open_snapshot(path: str | Path | Location, version: str | None = None) -> tuple[zarr.Group, str]:
    """The root group of `version` (a tag) or of main's head, read only, and its snapshot id
    (what a cache of anything derived from it is keyed by)."""
    repo = open_repository(path)
    if version is not None and version not in repo.list_tags():
        known = ", ".join(sorted(repo.list_tags())) or "none yet"
        raise DatasetError(f"{path}: no version {version!r}; versions: {known}")
    session = repo.readonly_session(tag=version) if version else repo.readonly_session(branch=layout.BRANCH)
    return _root_group(session.store, "r", path), str(session.snapshot_id)


def _root_group(store: Any, mode: Literal["r", "r+"], where: Any) -> zarr.Group:
    """The dataset's root group; an Icechunk repository without one (an init killed before
    its commit, or a repository of other data) is one line, not zarr's repr of the store."""
    try:
        return zarr.open_group(store, mode=mode)
    except zarr.errors.GroupNotFoundError as err:
        raise DatasetError(
            f"{where}: holds an Icechunk repository but no saeda dataset (no root group); "
            "run `saeda dataset init` there again, or choose another path"
        ) from err


def read_dataset(root: zarr.Group, source: str) -> DatasetRecord:
    """The root's document, checked for schema version and validated."""
    return DatasetRecord.from_json(copy.deepcopy(dict(root.attrs)), source)


def write_dataset(root: zarr.Group, record: DatasetRecord, source: str) -> None:
    write_document(root, record.to_json(), source)


def write_document(group: zarr.Group, doc: dict[str, Any], source: str) -> None:
    """A root or session-group document, validated; zarr keeps the dict it is given (and
    clears it on the next put), so `doc` must be the caller's own fresh copy."""
    validate(doc, layout.SCHEMA_NAME, source)
    group.attrs.put(doc)


def check_version_name(version: str) -> str:
    if not re.match(layout.VERSION_PATTERN, version):
        raise DatasetError(f"version {version!r} is not MAJOR.MINOR.PATCH (for example 1.0.0)")
    return version


def session_ids(root: zarr.Group) -> list[str]:
    return sorted(read_dataset(root, "dataset").sessions)
