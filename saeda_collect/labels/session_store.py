"""Labels of one session folder, kept in its `labels` Zarr subgroup.

    <session>/labels/zarr.json   a group whose attributes are one LabelState
                                 (labels.schema.json, "saeda.labels")

Only that one file is ever written; the session's frames and root attributes
are never touched. LocalStore writes zarr.json through a temporary file and a
rename, so a crash leaves the old state or the new one, never half of either.
"""

from __future__ import annotations

import copy
from pathlib import Path

import zarr

from saeda_collect.errors import LabelError
from saeda_collect.labels.state import SCHEMA_NAME, LabelChange, LabelState, apply_changes, rebase_changes
from saeda_collect.locks import exclusive
from saeda_collect.session.reader import Session
from saeda_collect.tasks import Task, get_task
from saeda_collect.validation import validate
from saeda_collect.windows import Window, compute_windows

LABELS_GROUP = "labels"


def _labels_path(session_path: Path) -> Path:
    return session_path / LABELS_GROUP


def load_session_labels(session: Session) -> LabelState:
    """The stored state, or the capture label (None: unlabelled) on every window when nothing is stored yet."""
    if not (_labels_path(session.path) / "zarr.json").is_file():
        return LabelState(default=session.label)
    store = zarr.storage.LocalStore(session.path, read_only=True)
    group = zarr.open_group(store, path=LABELS_GROUP, mode="r")
    return LabelState.from_dict(copy.deepcopy(dict(group.attrs)), source=str(_labels_path(session.path)))


def save_session_labels(session: Session, state: LabelState) -> None:
    """Validate and write `state` as the attributes of `<session>/labels` in one atomic write."""
    doc = state.to_dict()
    validate(doc, SCHEMA_NAME, str(_labels_path(session.path)))
    store = zarr.storage.LocalStore(session.path)
    # zarr keeps the dict it is given and clears it on the next put: always hand it a copy.
    if (_labels_path(session.path) / "zarr.json").is_file():
        zarr.open_group(store, path=LABELS_GROUP, mode="r+").attrs.put(copy.deepcopy(doc))
    else:
        zarr.create_group(store, path=LABELS_GROUP, attributes=copy.deepcopy(doc))


class SessionLabels:
    """A LabelTarget over one session folder."""

    def __init__(self, path: str | Path) -> None:
        self.session = Session(path)
        self.task: Task = get_task(self.session.task)
        self._state: LabelState | None = None
        self._windows: list[Window] | None = None

    def session_ids(self) -> list[str]:
        return [self.session.session_id]

    def state(self, session_id: str) -> LabelState:
        self._check(session_id)
        if self._state is None:
            self._state = load_session_labels(self.session)
        return self._state

    def windows(self, session_id: str) -> list[Window]:
        """The windows under the state's own windowing (ids only mean something under it)."""
        if self._windows is None:
            self._windows = compute_windows(self.session, self.state(session_id).window_params)
        return self._windows

    def commit(self, changes: dict[str, list[LabelChange]], message: str) -> None:
        """Apply every change in one write. `message` is for targets with a log (datasets)."""
        for session_id in changes:
            self._check(session_id)
        folder = _labels_path(self.session.path)
        folder.mkdir(exist_ok=True)  # the lock lives beside the labels: the session's own files stay untouched
        with exclusive(folder):  # read, rebase and write as one step among writers
            stored = load_session_labels(self.session)
            mine = rebase_changes(stored, changes.get(self.session.session_id, []), str(self.session.path))
            new = apply_changes(stored, mine)
            save_session_labels(self.session, new)
        self._state = new

    def _check(self, session_id: str) -> None:
        if session_id != self.session.session_id:
            raise LabelError(f"{self.session.path}: holds session {self.session.session_id}, not {session_id!r}")
