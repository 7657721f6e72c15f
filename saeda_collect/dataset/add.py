"""Copy sessions into a dataset, once each, in one commit.

A session already in the dataset (same id, same content hash) is skipped, so
adding it twice changes nothing. A session of another task, a session still
marked recording, one that `session verify` rejects (a missing chunk, frames of
another dtype or shape, fewer frames than stamps, stamps going backwards, a label
not in the task), or a different session under an id already present is refused
before anything is written; a chunk that fails its checksum while it is copied
aborts the commit, naming the session and array.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import icechunk
import zarr

from saeda_collect.dataset import integrity, layout
from saeda_collect.dataset.copy import copy_array
from saeda_collect.dataset.repo import Draft, commit_change, new_fork, now_iso, open_repository, open_root, read_dataset, write_dataset
from saeda_collect.dataset.sessions import read_session_group, resplit, write_session_group
from saeda_collect.errors import DatasetError
from saeda_collect.labels import load_session_labels
from saeda_collect.progress import SILENT, Advance, Progress
from saeda_collect.records.dataset import DatasetRecord, SessionEntry, SessionGroup
from saeda_collect.session import layout as session_layout
from saeda_collect.session.nodes import array_at
from saeda_collect.session.reader import Session
from saeda_collect.session.verify import verify
from saeda_collect.windows import Window, WindowParams, compute_windows


@dataclass
class AddReport:
    added: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)  # already in the dataset, same content


def _check(session: Session, record: DatasetRecord) -> bool:
    """True if the session must be copied, False if it is already there unchanged."""
    if session.task != record.task:
        raise DatasetError(
            f"{session.path}: session task is {session.task!r} but the dataset's task is {record.task!r}; add it to a {session.task} dataset"
        )
    if session.status == session_layout.STATUS_RECORDING:
        raise DatasetError(f"{session.path}: session is still marked recording; run `saeda session repair {session.path}` first")
    problems = verify(session.path, decode=False)  # _copy decodes every chunk, checksums included
    if problems:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise DatasetError(f"{session.path}: refused, {problems[0]}{more}; see `saeda session verify {session.path}`")
    known = record.sessions.get(session.session_id)
    if known is None:
        return True
    hashes = {}
    for key in integrity.session_arrays(session.sensors):
        with _refused_if_damaged(session, key):
            hashes[key] = integrity.array_hashes(array_at(session.root, key))
    if integrity.content_hash(hashes) != known.content_hash:
        raise DatasetError(
            f"{session.path}: a different session with id {session.session_id} is already in the dataset; it cannot be replaced"
        )
    return False


def _upload(repo: icechunk.Repository, session: Session, advance: Advance) -> tuple[icechunk.ForkSession, dict[str, list[str]]]:
    """The session's arrays, written once into a fork of the dataset (outside the writers'
    turn: uploads run at once); returns it and the arrays' chunk hashes."""
    fork = new_fork(repo)
    group = zarr.open_group(fork.store, mode="r+").create_group(layout.session_group(session.session_id))
    hashes = {}
    for sensor in session.sensors:
        sub = group.create_group(sensor, attributes=dict(session.root[sensor].attrs))
        for name in session_layout.ARRAYS:
            on_rows = advance if name == session_layout.FRAMES else None
            key = layout.array_key(sensor, name)
            with _refused_if_damaged(session, key):
                hashes[key] = copy_array(array_at(session.root, key), sub, name, on_rows)
    return fork, hashes


@contextlib.contextmanager
def _refused_if_damaged(session: Session, key: str) -> Iterator[None]:
    """A codec's failure while `key` of the session is read (a checksum mismatch, a damaged
    block) becomes the refusal that names it."""
    try:
        yield
    except (ValueError, RuntimeError) as err:
        raise DatasetError(
            f"{session.path}: {key} is damaged ({err}); nothing was added, see `saeda session verify {session.path}`"
        ) from err


def _labels(session: Session, params: WindowParams) -> dict[str, Any]:
    """The session's labels, under the dataset's windowing (window ids only mean something under one)."""
    state = load_session_labels(session)
    if state.overrides and state.window_params != params:
        raise DatasetError(
            f"{session.path}: its window labels were made with windows {state.window_params.to_dict()}, "
            f"the dataset uses {params.to_dict()}; relabel under the dataset's windowing or init the dataset with the session's"
        )
    return replace(state, window_params=params).to_dict()


@dataclass
class _Upload:
    """A new session, uploaded, with everything its entry needs except the dataset's head."""

    session: Session
    fork: icechunk.ForkSession
    hashes: dict[str, list[str]]
    windows: list[Window]
    labels: dict[str, Any]


def add_sessions(path: str | Path, session_paths: Sequence[str | Path], progress: Progress = SILENT) -> AddReport:
    """Add sessions to main's head of the dataset at `path`, as ONE commit (or none if nothing is new).

    Each new session's arrays are uploaded once, then the commit is tried on the head
    (and on another writer's newer head: `repo.commit_change`), checking each session again.
    """
    sessions = [Session(p) for p in session_paths]
    record = read_dataset(open_root(path), str(path))
    params = record.window_params
    unique = list({s.session_id: s for s in sessions}.values())
    checked = [(s, compute_windows(s, params), _labels(s, params)) for s in unique if _check(s, record)]
    advance = progress.task("adding sessions (frames)", sum(s.n_frames(sensor) for s, _, _ in checked for sensor in s.sensors))
    repo = open_repository(path)  # one for every upload
    uploads = [_Upload(s, *_upload(repo, s, advance), windows, labels) for s, windows, labels in checked]
    added, _ = commit_change(path, "add sessions " + ", ".join(s.session_id for s in unique), lambda draft: _add(draft, uploads, str(path)))
    ids = [s.session_id for s in sessions]
    return AddReport(added, [sid for i, sid in enumerate(ids) if sid not in added or sid in ids[:i]])


def _add(draft: Draft, uploads: list[_Upload], source: str) -> list[str]:
    """One try: the uploads not in the head meanwhile become entries, and the splits are
    redrawn; returns the ids added."""
    added = []
    record = read_dataset(draft.root, source)
    groups = {sid: read_session_group(draft.root, sid, source) for sid in record.sessions}
    entries = dict(record.sessions)
    for up in uploads:
        sid, chash = up.session.session_id, integrity.content_hash(up.hashes)
        if sid in entries:  # another writer added it since we looked
            if entries[sid].content_hash != chash:
                raise DatasetError(
                    f"{up.session.path}: a different session with id {sid} was added to the dataset meanwhile; it cannot be replaced"
                )
            continue
        draft.include(up.fork)
        groups[sid] = SessionGroup.new(up.session.record, chash, up.hashes, up.windows, up.labels)
        write_session_group(draft.root, sid, groups[sid])
        entries[sid] = SessionEntry.of(up.session.record, str(up.session.path), chash, len(up.windows), now_iso())
        added.append(sid)
    if added:
        write_dataset(draft.root, resplit(draft.root, replace(record, sessions=entries), groups), source)
    return added
