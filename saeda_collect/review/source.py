"""Turn what `saeda review` is given into one session to show, with its windows and labels.

TARGET is a session folder, a dataset version (`PATH@1.0.0`) or a pack
(`X.zarr.zip`). A dataset holds many sessions: `session_id` or `label` picks
one, else the first is shown and the others are listed so the user can pick.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from saeda_collect.addresses import SESSION, resolve
from saeda_collect.errors import LabelError, SessionError
from saeda_collect.labels import LabelChange, LabelState, load_session_labels
from saeda_collect.labels.mixed import MIXED, mixed_windows
from saeda_collect.session.verify import open_checked
from saeda_collect.session.view import SessionView
from saeda_collect.tasks import label_text
from saeda_collect.windows import Window, compute_windows


@dataclass(frozen=True)
class WindowView:
    """One window as the annotator sees it: bounds, current label ("unlabelled" where none), quality, label history."""

    id: int
    start_s: float
    end_s: float
    label: str
    low_quality: bool
    reasons: tuple[str, ...]
    history: tuple[LabelChange, ...] = ()


@dataclass
class ReviewItem:
    """One session ready to log: the session, its windows, and where it came from."""

    session: SessionView
    windows: list[WindowView]
    origin: str
    others: list[str] = field(default_factory=list)  # "id (label)" of the sessions not shown


def frame_times(session: SessionView, sensor: str) -> np.ndarray:
    """Arrival times from session start as timedelta64[ns]: exact, where float seconds would round."""
    return (np.asarray(session.stamps_ns(sensor), dtype=np.int64) - session.start_ns).astype("timedelta64[ns]")


def window_views(windows: list[Window], state: LabelState) -> list[WindowView]:
    """Join windows with their current labels ("mixed" across a change: labels/mixed.py)
    and per-window history."""
    history: dict[int, list[LabelChange]] = {}
    for change in state.history:
        history.setdefault(change.window, []).append(change)
    labels = [state.label(w.id) for w in windows]
    mixed = mixed_windows(windows, labels)
    return [
        WindowView(
            w.id, w.start_s, w.end_s, MIXED if i in mixed else label_text(label), w.low_quality, w.reasons, tuple(history.get(w.id, ()))
        )
        for i, (w, label) in enumerate(zip(windows, labels, strict=True))
    ]


def open_review(target: str | Path, *, session_id: str | None = None, label: str | None = None) -> ReviewItem:
    """The session to show for TARGET; SessionError/DatasetError name what is wrong."""
    named = resolve(target, error=SessionError)
    if named.kind == SESSION:
        return _from_session_folder(named.path, session_id, label)
    return _from_dataset(named.text, session_id, label)


def _from_session_folder(path: Path, session_id: str | None, label: str | None) -> ReviewItem:
    session = open_checked(path)
    if session_id is not None and session_id != session.session_id:
        raise SessionError(f"{path}: holds session {session.session_id}, not {session_id!r}; drop --session or pick another folder")
    state = load_session_labels(session)
    if label is not None and label != session.label:
        raise SessionError(
            f"{path}: session {session.session_id} was captured as {label_text(session.label)!r}, not {label!r}; drop --label"
        )
    windows = compute_windows(session, state.window_params)
    return ReviewItem(session, window_views(windows, state), origin=f"session folder {path}")


def _from_dataset(target: str, session_id: str | None, label: str | None) -> ReviewItem:
    # Imported here: the dataset package pulls in icechunk, which a session review never needs.
    from saeda_collect.dataset.reader import open_version

    version = open_version(target)
    ids = list(version.sessions())
    chosen = _pick_session(target, ids, version, session_id, label)
    others = [f"{sid} ({label_text(version.session(sid).label)})" for sid in ids if sid != chosen]
    windows = version.windows(chosen)
    state = version.labels(chosen)
    return ReviewItem(version.session(chosen), window_views(windows, state), origin=f"dataset {target}", others=others)


def _pick_session(target: str, ids: list[str], version: Any, session_id: str | None, label: str | None) -> str:
    from saeda_collect.errors import DatasetError

    if not ids:
        raise DatasetError(f"{target}: holds no sessions; add one with `saeda dataset add`")
    if session_id is not None:
        if session_id not in ids:
            raise DatasetError(f"{target}: no session {session_id!r}; it holds {', '.join(ids)}")
        return session_id
    if label is not None:
        # A session matches when any of its windows carries the class (overrides included).
        present = {sid: {version.labels(sid).default, *version.labels(sid).overrides.values()} - {None} for sid in ids}
        matching = [sid for sid in ids if label in present[sid]]
        if not matching:
            labels = sorted(set().union(*present.values()))
            raise DatasetError(f"{target}: no session labelled {label!r}; labels present: {', '.join(labels)}")
        return matching[0]
    return ids[0]


def window_span(windows: list[WindowView], window: int) -> tuple[float, float]:
    """Start and end seconds of window `window`; LabelError if there is no such window."""
    for w in windows:
        if w.id == window:
            return w.start_s, w.end_s
    known = f"ids run 0..{len(windows) - 1}" if windows else "the session has no windows"
    raise LabelError(f"window {window} does not exist; {known}")
