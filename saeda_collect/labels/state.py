"""The labels of a session's windows, and how a change to them is planned.

A session is captured under one label (its `default`), or under none (default
None: captured --unlabelled, its windows have no label); an annotator later
changes the label of single windows (`overrides`). Every change is kept in
`history` with who, when, the old and the new value. Window ids only mean
something under one windowing, so the state keeps its `window_params`.

Changing labels is two steps so that a file of many rows is all or nothing:
`plan_changes` validates every request and returns the changes without applying
any; a `LabelTarget` then commits them in one write.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterator, Mapping
from dataclasses import asdict, dataclass, field, replace
from datetime import UTC, datetime
from typing import Any, Protocol

from saeda_collect.errors import LabelError
from saeda_collect.tasks import Task
from saeda_collect.validation import check_schema_version, check_text, schema_version, validate
from saeda_collect.windows import Window, WindowParams

SCHEMA_ID = "saeda.labels"
SCHEMA_NAME = "labels"
SOURCE_CLI = "command line"
# Window bounds are rounded to microseconds; a range read off the viewer may be off by as much.
_TOLERANCE_S = 1e-6


@dataclass(frozen=True)
class LabelChange:
    """One entry of history: window `window` of `session_id` went from `old` to `new`."""

    session_id: str
    window: int
    old: str | None  # None: the window had no label
    new: str | None  # None: the label was taken back (an undo to no label)
    annotator: str
    at: str  # ISO-8601 UTC
    note: str
    source: str  # "command line" or "labels.csv row 3"


@dataclass
class LabelState:
    """The labels of ONE session."""

    default: str | None  # the label given at capture; None: captured --unlabelled
    overrides: dict[int, str | None] = field(default_factory=dict)  # window id -> label, where changed
    history: list[LabelChange] = field(default_factory=list)
    window_params: WindowParams = field(default_factory=WindowParams)

    def label(self, window: int) -> str | None:
        """The window's current label; None where it has none."""
        return self.overrides.get(window, self.default)

    def labels_under(self, params: WindowParams, windows: list[Window]) -> list[str | None] | None:
        """Each window's current label (None: no label) under the windowing `params`; None
        where that cannot be known: ids match only the labels' own windowing (length and
        stride), and under another one only while no window was relabelled."""
        same = (params.length_s, params.stride_s) == (self.window_params.length_s, self.window_params.stride_s)
        if same or not self.overrides:
            return [self.label(w.id) if same else self.default for w in windows]
        return None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready, with schema id and version; valid against labels.schema.json."""
        return {
            "schema": SCHEMA_ID,
            "schema_version": schema_version(SCHEMA_NAME),
            "default": self.default,
            "overrides": {str(k): v for k, v in sorted(self.overrides.items())},
            "history": [asdict(c) for c in self.history],
            "window_params": self.window_params.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any], source: str = "label state") -> LabelState:
        """Validate `d` (schema, version) and build the state; SchemaError names `source`."""
        check_schema_version(SCHEMA_NAME, d.get("schema_version", "0"), source)
        validate(d, SCHEMA_NAME, source)
        return cls(
            default=d["default"],
            overrides={int(k): v for k, v in d["overrides"].items()},
            history=[LabelChange(**c) for c in d["history"]],
            window_params=WindowParams.from_dict(d["window_params"]),
        )


@dataclass(frozen=True)
class LabelRequest:
    """What an annotator asked for, before validation: a label for a window id or a time range.

    start_s/end_s are seconds from session start (the Rerun timeline's seconds);
    the range selects every window lying wholly inside [start_s, end_s].
    `annotator`, where given (a CSV column), overrides the annotator of the run.
    `label` None takes the label back (an undo to no label).
    """

    label: str | None
    session_id: str | None = None
    window: int | None = None
    start_s: float | None = None
    end_s: float | None = None
    note: str = ""
    source: str = SOURCE_CLI
    annotator: str | None = None


class LabelTarget(Protocol):
    """Something holding labelled sessions: one session folder, or a dataset branch."""

    task: Task

    def session_ids(self) -> list[str]: ...

    def windows(self, session_id: str) -> list[Window]: ...

    def state(self, session_id: str) -> LabelState: ...

    def commit(self, changes: dict[str, list[LabelChange]], message: str) -> None:
        """Apply every change in one write, or none of them."""
        ...


def now_iso() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def plan_changes(
    task: Task,
    windows: Mapping[str, list[Window]],
    states: Mapping[str, LabelState],
    requests: list[LabelRequest],
    annotator: str,
) -> dict[str, list[LabelChange]]:
    """Validate every request, then return the changes per session id; nothing is applied.

    Raises LabelError naming the source (row) and value for: a control character
    in a label, session id, note or annotator (history keeps them, `show` prints
    them), an unknown class, a window id that does not exist, a time range outside
    the session or holding no whole window, two requests giving one window
    different labels, and a missing session id where there are several sessions.
    Where several requests are bad, the first is named and the others counted. A
    request that would set a window to the label it already has makes no change
    (and no history entry).
    """
    errors: list[str] = []
    chosen: dict[tuple[str, int], LabelRequest] = {}
    for request in requests:
        try:
            _check_texts(request, annotator)
            session_id = _session_of(request, windows)
            if request.label is not None:
                task.check_label(request.label)
            for window in _windows_of(request, session_id, windows[session_id]):
                _choose(chosen, (session_id, window), request)
        except LabelError as err:
            errors.append(str(err) if str(err).startswith(request.source) else f"{request.source}: {err}")
    if errors:
        more = f" (and {len(errors) - 1} more bad rows; nothing was changed)" if len(errors) > 1 else ""
        raise LabelError(errors[0] + more)
    return _changes(chosen, states, annotator)


def _check_texts(request: LabelRequest, annotator: str) -> None:
    texts = {"label": request.label, "session_id": request.session_id, "note": request.note, "annotator": request.annotator or annotator}
    for name, value in texts.items():
        if value is not None:
            check_text(value, name, request.source, error=LabelError)


def _session_of(request: LabelRequest, windows: Mapping[str, list[Window]]) -> str:
    if request.session_id is None:
        if len(windows) == 1:
            return next(iter(windows))
        raise LabelError(f"{request.source}: no session id, and the target has {len(windows)} sessions; give the session id")
    if request.session_id not in windows:
        raise LabelError(f"{request.source}: unknown session id {request.session_id!r}; see `saeda label show`")
    return request.session_id


def _windows_of(request: LabelRequest, session_id: str, windows: list[Window]) -> list[int]:
    has_range = request.start_s is not None or request.end_s is not None
    if (request.window is None) == (not has_range):
        raise LabelError(f"{request.source}: give either a window id or a time range (start and end seconds), not both or neither")
    if not windows:
        raise LabelError(f"{request.source}: session {session_id} has no windows (shorter than one window?)")
    if request.window is not None:
        if not 0 <= request.window < len(windows):
            raise LabelError(
                f"{request.source}: window {request.window} does not exist in session {session_id}; ids run 0..{len(windows) - 1}"
            )
        return [request.window]
    return _windows_in_range(request, session_id, windows)


def _windows_in_range(request: LabelRequest, session_id: str, windows: list[Window]) -> list[int]:
    start, end = request.start_s, request.end_s
    if start is None or end is None:
        raise LabelError(f"{request.source}: a time range needs both a start and an end (seconds from session start)")
    if not start < end:
        raise LabelError(f"{request.source}: time range {start}..{end} s needs a start below its end")
    first, last = windows[0].start_s, windows[-1].end_s
    if end <= first or start >= last:
        raise LabelError(
            f"{request.source}: time range {start}..{end} s is outside session {session_id}, whose windows cover {first}..{last} s"
        )
    inside = [w.id for w in windows if w.start_s >= start - _TOLERANCE_S and w.end_s <= end + _TOLERANCE_S]
    if not inside:
        near = min(windows, key=lambda w: abs(w.start_s - start) + abs(w.end_s - end))
        raise LabelError(
            f"{request.source}: no window lies wholly inside {start}..{end} s in session {session_id}; "
            f"the nearest is window {near.id} at {near.start_s}..{near.end_s} s"
        )
    return inside


def _choose(chosen: dict[tuple[str, int], LabelRequest], key: tuple[str, int], request: LabelRequest) -> None:
    earlier = chosen.get(key)
    if earlier is not None and earlier.label != request.label:
        raise LabelError(
            f"{request.source}: window {key[1]} of session {key[0]} gets label {request.label!r} here "
            f"but {earlier.label!r} in {earlier.source}; keep one"
        )
    chosen.setdefault(key, request)


def _changes(chosen: dict[tuple[str, int], LabelRequest], states: Mapping[str, LabelState], annotator: str) -> dict[str, list[LabelChange]]:
    at = now_iso()
    changes: dict[str, list[LabelChange]] = {}
    for (session_id, window), request in sorted(chosen.items()):
        old = states[session_id].label(window)
        if old == request.label:
            continue
        who = request.annotator or annotator
        change = LabelChange(session_id, window, old, request.label, who, at, request.note, request.source)
        changes.setdefault(session_id, []).append(change)
    return changes


def apply_changes(state: LabelState, changes: list[LabelChange]) -> LabelState:
    """A new state with `changes` applied in order and appended to history (pure)."""
    overrides = dict(state.overrides)
    for change in changes:
        if change.new == state.default:
            overrides.pop(change.window, None)  # back to the capture label: no override needed
        else:
            overrides[change.window] = change.new
    return replace(state, overrides=overrides, history=[*state.history, *changes])


def rebase_changes(stored: LabelState, changes: list[LabelChange], source: str) -> list[LabelChange]:
    """`changes` (planned against an older state) onto `stored`, as written meanwhile by
    another writer: a window that writer left alone takes the change; one it set to the
    same label needs none; one it set to another label is a conflict, a LabelError
    naming the window (nothing of this call is applied)."""
    rebased = []
    for change in changes:
        now = stored.label(change.window)
        if now == change.new:
            continue
        if now != change.old:
            raise LabelError(
                f"{source}: window {change.window} of {change.session_id} was set to {now!r} by another writer meanwhile, "
                f"not {change.new!r}; nothing of this command was applied, look (saeda label show) and run it again"
            )
        rebased.append(change)
    return rebased


def set_labels(target: LabelTarget, requests: list[LabelRequest], annotator: str, message: str = "") -> dict[str, list[LabelChange]]:
    """Plan `requests` against `target` and commit them all at once; returns what changed.

    The one entry point for every labeller (CLI, CSV import, a viewer key press).
    """
    ids = target.session_ids()
    # Lazy: only the sessions a request names get their windows computed.
    windows = _Lazy(ids, target.windows)
    states = _Lazy(ids, target.state)
    changes = plan_changes(target.task, windows, states, requests, annotator)
    if changes:
        target.commit(copy.deepcopy(changes), message or _message(changes, annotator))
    return changes


class _Lazy(Mapping[str, Any]):
    """session id -> value, computed on first access."""

    def __init__(self, ids: list[str], load: Callable[[str], Any]) -> None:
        self._ids, self._load = list(ids), load
        self._cache: dict[str, Any] = {}

    def __getitem__(self, key: str) -> Any:
        if key not in self._ids:
            raise KeyError(key)
        if key not in self._cache:
            self._cache[key] = self._load(key)
        return self._cache[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._ids)

    def __len__(self) -> int:
        return len(self._ids)


def _message(changes: dict[str, list[LabelChange]], annotator: str) -> str:
    n = sum(len(c) for c in changes.values())
    return f"label {n} window(s) in {len(changes)} session(s) by {annotator}"
