"""Label windows on a dataset's main branch: a LabelTarget for `saeda label set DATASET ...`
(and, read only, a released version or a pack for `saeda label show`); and
`open_label_target`, which opens whatever an annotator names (a session folder too).

All changes of one call land as ONE Icechunk commit; `saeda dataset tag` then
releases them as a new version. Released tags are never touched.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import zarr

from saeda_collect.addresses import SESSION, resolve
from saeda_collect.dataset.reader import DatasetVersion, open_version
from saeda_collect.dataset.repo import commit_change, open_root, read_dataset, write_dataset
from saeda_collect.dataset.sessions import read_session_group, resplit, write_session_group
from saeda_collect.errors import LabelError
from saeda_collect.labels import LabelChange, LabelState, LabelTarget, SessionLabels, apply_changes
from saeda_collect.labels.state import rebase_changes
from saeda_collect.tasks import Task
from saeda_collect.windows import Window


class VersionLabels:
    """The labels of every session of a dataset version, read only: a released tag or a
    pack (`saeda label show PATH@TAG`); a tag is never rewritten."""

    def __init__(self, version: DatasetVersion) -> None:
        self._head = version
        self.task: Task = version.task

    def session_ids(self) -> list[str]:
        return self._head.sessions()

    def windows(self, session_id: str) -> list[Window]:
        return self._head.windows(self._check(session_id))

    def state(self, session_id: str) -> LabelState:
        return self._head.labels(self._check(session_id))

    def commit(self, changes: dict[str, list[LabelChange]], message: str) -> None:
        raise LabelError(f"{self._head.address}: a released version is never rewritten; label the branch, then tag a new version")

    def _check(self, session_id: str) -> str:
        if session_id not in self._head.record.sessions:
            raise LabelError(
                f"{self._head.address}: no session {session_id!r} in the dataset; see `saeda dataset info {self._head.address}`"
            )
        return session_id


class DatasetLabels(VersionLabels):
    """The labels of every session on main's head of the dataset at `path`."""

    def __init__(self, path: str | Path) -> None:
        self.path = str(path)  # a folder or s3://BUCKET/PREFIX
        super().__init__(DatasetVersion(open_root(self.path), self.path))

    def commit(self, changes: dict[str, list[LabelChange]], message: str) -> None:
        """Apply every change and commit once, rebased onto what others committed since it was
        read (a window another writer set to another label meanwhile is a LabelError)."""
        for session_id in changes:
            self._check(session_id)
        commit_change(self.path, message, lambda draft: self._apply(draft.root, changes))
        self._head = DatasetVersion(open_root(self.path), self.path)

    def _apply(self, root: zarr.Group, changes: dict[str, list[LabelChange]]) -> None:
        """One try: the changes rebased onto the head (another writer's, after a lost race)."""
        record = read_dataset(root, self.path)
        groups = {sid: read_session_group(root, sid, self.path) for sid in record.sessions}
        for sid, session_changes in changes.items():
            stored = LabelState.from_dict(dict(groups[sid].labels), f"{self.path} session {sid} labels")
            mine = rebase_changes(stored, session_changes, self.path)
            groups[sid] = replace(groups[sid], labels=apply_changes(stored, mine).to_dict())
            write_session_group(root, sid, groups[sid])
        write_dataset(root, resplit(root, record, groups), self.path)


def open_label_target(target: str, *, read_only: bool = False) -> LabelTarget:
    """A session folder -> SessionLabels; a dataset repository -> DatasetLabels (its branch).

    A released version (PATH@TAG) or a pack is refused for writing (a released tag is
    never rewritten); with `read_only` (label show) it opens as VersionLabels.
    """
    named = resolve(target, error=LabelError)
    if named.kind == SESSION:
        return SessionLabels(named.path)
    if not named.released:
        return DatasetLabels(named.where)
    if read_only:
        return VersionLabels(open_version(target))
    raise LabelError(
        f"{target}: labels of a released version are never rewritten; label the branch ({named.where}), then tag a new version"
    )
