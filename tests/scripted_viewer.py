"""A ViewerLink the test scripts, so the label pad's tests (terminal and web) need no native viewer."""

from __future__ import annotations

from saeda_collect.annotate.viewer_link import TimeRange
from saeda_collect.review.viewer import ViewerError


class ScriptedViewer:
    """A ViewerLink whose selection and cursor the test sets; it records what is shown and sent."""

    def __init__(self) -> None:
        self.span: TimeRange | None = None
        self.cursor = 0.0
        self.shown: list[tuple[TimeRange | None, float]] = []
        self.sent = 0
        self.gone = False
        self.timeline = "session_time"

    def selection(self) -> TimeRange | None:
        self._alive()
        if self.span is not None and self.timeline != "session_time":
            raise ViewerError(f"the time selection is on timeline {self.timeline!r}, not 'session_time'")
        return self.span

    def cursor_s(self) -> float:
        self._alive()
        return self.cursor

    def show(self, span: TimeRange | None, cursor_s: float) -> None:
        self._alive()
        self.span, self.cursor = span, cursor_s
        self.shown.append((span, cursor_s))

    def send(self, log) -> None:
        self._alive()
        self.sent += 1

    def _alive(self) -> None:
        if self.gone:
            raise ViewerError("the Rerun viewer at rerun+http://127.0.0.1:1/proxy does not answer")
