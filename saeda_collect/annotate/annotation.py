"""One annotator labelling one session beside a Rerun viewer: the object both faces of
the label pad (the terminal, the web page) drive; neither holds logic of its own.

A key is pressed, the viewer is asked what it shows (the dragged selection, the cursor),
the change goes through `set_labels` (history and locks as for every labeller), and the
lanes and the label panel are logged again into the viewer. Every key answers with one
status line; a bad state (a selection on another timeline or holding no whole window,
the viewer gone, another writer's label in the way) is that line, and nothing is
written.

Keys (the contract; see KEYS): 1-9 the task's classes in its order, s spread, n / p
next / previous window needing attention, u undo, q quit.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from saeda_collect.annotate.attention import next_window, unlabelled
from saeda_collect.annotate.panel import log_labels
from saeda_collect.annotate.viewer_link import TimeRange, ViewerLink
from saeda_collect.errors import LabelError
from saeda_collect.labels import LabelChange, LabelRequest, LabelTarget, set_labels
from saeda_collect.labels.mixed import mixed_windows
from saeda_collect.review.viewer import ViewerError
from saeda_collect.suggestions import Suggestions
from saeda_collect.tasks import label_text
from saeda_collect.windows import Window, window_at

PAD_SOURCE = "label pad"
RECENT = 8  # status lines the panel keeps
KEYS = {
    "s": "spread the cursor window's label over its suggested segment",
    "n": "next window needing attention",
    "p": "previous window needing attention",
    "u": "undo the last change",
    "q": "quit",
}


@dataclass(frozen=True)
class Outcome:
    """What one key did: its status line, the changes written, and whether to stop."""

    line: str
    ok: bool = True
    changes: tuple[LabelChange, ...] = ()
    quit: bool = False


@dataclass
class Annotation:
    """The pad's state for session `session_id` of the target `open_target()` opens."""

    open_target: Callable[[], LabelTarget]
    session_id: str
    viewer: ViewerLink
    annotator: str
    suggestions: Suggestions | None = None
    target: LabelTarget = field(init=False)
    windows: list[Window] = field(init=False)
    done: list[list[LabelChange]] = field(default_factory=list)  # undo stack: what each key changed
    recent: list[str] = field(default_factory=list)  # the last status lines, newest last

    def __post_init__(self) -> None:
        self.target = self.open_target()
        if self.session_id not in self.target.session_ids():
            raise LabelError(f"no session {self.session_id!r} here; it holds {', '.join(self.target.session_ids())}")
        self.windows = self.target.windows(self.session_id)
        self.classes = list(self.target.task.labels[:9])

    # --- what the faces show ---------------------------------------------------------
    def legend(self) -> list[tuple[str, str]]:
        return [(str(i + 1), name) for i, name in enumerate(self.classes)] + list(KEYS.items())

    def labels(self) -> list[str | None]:
        state = self.target.state(self.session_id)
        return [state.label(w.id) for w in self.windows]

    def mixed(self) -> set[int]:
        return mixed_windows(self.windows, self.labels())

    def left(self) -> int:
        """Windows still needing a label (not labelled, not across a change)."""
        return len(unlabelled(self.labels(), self.mixed()))

    def progress(self) -> str:
        """The line every face shows under its keys: how many windows are left."""
        return f"{self.left()} of {len(self.windows)} windows left to label"

    # --- keys ------------------------------------------------------------------------
    def press(self, key: str) -> Outcome:
        """Do what `key` means; a bad state is a one-line Outcome (ok False), nothing written."""
        try:
            outcome = self._dispatch(key)
        except (LabelError, ViewerError) as err:
            if isinstance(err, LabelError):
                self.target = self.open_target()  # another writer's state: plan the next key on it
            outcome = Outcome(f"{key}: {err}", ok=False)
        self.recent = [*self.recent, outcome.line][-RECENT:]
        if not outcome.quit:
            try:
                self.viewer.send(lambda rec: log_labels(rec, self))
            except ViewerError as err:  # what was written stays written: say it is not shown
                outcome = Outcome(
                    outcome.line if not outcome.ok else f"{outcome.line}; not shown: {err}", ok=False, changes=outcome.changes
                )
        return outcome

    def _dispatch(self, key: str) -> Outcome:
        if key.isdigit() and 1 <= int(key) <= len(self.classes):
            return self.label(self.classes[int(key) - 1])
        actions: dict[str, Callable[[], Outcome]] = {
            "s": self.spread,
            "n": lambda: self.go(+1),
            "p": lambda: self.go(-1),
            "u": self.undo,
            "q": lambda: Outcome("bye", quit=True),
        }
        if key not in actions:
            keys = f"1-{len(self.classes)}, " + ", ".join(KEYS)
            return Outcome(f"{key!r}: not a key of the pad ({keys})", ok=False)
        return actions[key]()

    def label(self, name: str) -> Outcome:
        """Every window wholly inside the viewer's selection, or the window under its cursor."""
        span = self.viewer.selection()
        if span is not None:
            where = f"selection {span.start_s:.2f}-{span.end_s:.2f} s"
            request = LabelRequest(
                name, session_id=self.session_id, start_s=span.start_s, end_s=span.end_s, source=f"{PAD_SOURCE} ({where})"
            )
        else:
            window = self._window_under_cursor()
            where = f"w{window.id} under the cursor"
            request = LabelRequest(name, session_id=self.session_id, window=window.id, source=f"{PAD_SOURCE} (cursor in w{window.id})")
        return self._apply([request], f"{name} on {where}")

    def spread(self) -> Outcome:
        """The cursor window's label (or, where it has none, the run's for its segment) over
        every window wholly inside its suggested segment."""
        window = self._window_under_cursor()
        segment = None if self.suggestions is None else self.suggestions.segment_at((window.start_s + window.end_s) / 2)
        if segment is None:
            raise LabelError("no suggested segments for this session: label a selection instead (drag a range, press a class key)")
        name = self.target.state(self.session_id).label(window.id) or segment.label
        if name is None:
            raise LabelError(f"w{window.id} has no label to spread and its segment no suggested one: press a class key first")
        request = LabelRequest(
            name,
            session_id=self.session_id,
            start_s=segment.start_s,
            end_s=segment.end_s,
            source=f"{PAD_SOURCE} (spread over {segment.start_s:.2f}-{segment.end_s:.2f} s)",
        )
        return self._apply([request], f"{name} spread over {segment.start_s:.2f}-{segment.end_s:.2f} s")

    def go(self, direction: int) -> Outcome:
        """Move the viewer's cursor (and selection: the window's segment) to the next window needing attention."""
        todo = unlabelled(self.labels(), self.mixed())
        window = next_window(self.windows, todo, self.suggestions, self.viewer.cursor_s(), direction)
        if window is None:
            return Outcome(f"nothing needs attention: every window is labelled or across a change ({len(self.windows)} windows)")
        segment = None if self.suggestions is None else self.suggestions.segment_at((window.start_s + window.end_s) / 2)
        # The viewer slides a range that starts before its first data: start it at the first window.
        span = (
            TimeRange(max(segment.start_s, self.windows[0].start_s), segment.end_s) if segment else TimeRange(window.start_s, window.end_s)
        )
        self.viewer.show(span, (window.start_s + window.end_s) / 2)
        state = label_text(self.labels()[window.id])
        return Outcome(
            f"{'next' if direction > 0 else 'previous'}: w{window.id} ({window.start_s:.1f}-{window.end_s:.1f} s, {state}), "
            f"selected {span.start_s:.1f}-{span.end_s:.1f} s; {len(todo)} left"
        )

    def undo(self) -> Outcome:
        """Put back the labels the last change replaced (a new history entry each)."""
        if not self.done:
            return Outcome("nothing to undo")
        last = self.done[-1]
        requests = [LabelRequest(c.old, session_id=c.session_id, window=c.window, source=f"{PAD_SOURCE} (undo)") for c in last]
        outcome = self._apply(requests, "undo", record=False)
        self.done.pop()
        return outcome

    # --- helpers ---------------------------------------------------------------------
    def _window_under_cursor(self) -> Window:
        t_s = self.viewer.cursor_s()
        window = window_at(self.windows, t_s)
        if window is None:
            span = f"{self.windows[0].start_s:.2f}-{self.windows[-1].end_s:.2f} s" if self.windows else "nothing: it has no windows"
            raise LabelError(f"no window under the cursor at {t_s:.2f} s; the windows cover {span}")
        return window

    def _apply(self, requests: list[LabelRequest], what: str, *, record: bool = True) -> Outcome:
        changes = set_labels(self.target, requests, self.annotator, message=f"{what} by {self.annotator} ({PAD_SOURCE})")
        mine = [c for per_session in changes.values() for c in per_session]
        if record and mine:
            self.done.append(mine)
        return Outcome(f"{what}: {describe(mine)}; {self.left()} left", changes=tuple(mine))


def describe(changes: list[LabelChange]) -> str:
    """'w3-w5 unlabelled -> tiles, w9 leather -> tiles' (runs of one old and new label), or nothing changed."""
    if not changes:
        return "nothing changed (the windows already have that label)"
    runs: list[list[LabelChange]] = []
    for c in sorted(changes, key=lambda c: c.window):
        last = runs[-1][-1] if runs else None
        if last is not None and (last.old, last.new) == (c.old, c.new) and c.window == last.window + 1:
            runs[-1].append(c)
        else:
            runs.append([c])
    parts = [
        f"w{r[0].window}" + (f"-w{r[-1].window}" if len(r) > 1 else "") + f" {label_text(r[0].old)} -> {label_text(r[0].new)}" for r in runs
    ]
    return f"{len(changes)} window(s) " + ", ".join(parts)
