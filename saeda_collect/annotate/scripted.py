"""A ViewerLink driven by a script instead of a person at a viewer: tests and the effort
benchmark (tools/bench_annotation.py) set its selection and cursor, as a drag or a click
in the native viewer would, and read back what the annotation showed and sent."""

from __future__ import annotations

from typing import Any

from saeda_collect.annotate.viewer_link import TimeRange
from saeda_collect.review import paths
from saeda_collect.review.viewer import ViewerError


class ScriptedViewer:
    """A ViewerLink whose selection and cursor the script sets; it records what is shown and sent."""

    def __init__(self) -> None:
        self.span: TimeRange | None = None
        self.cursor = 0.0
        self.shown: list[tuple[TimeRange | None, float]] = []
        self.sent = 0
        self.gone = False
        self.timeline = paths.TIMELINE

    def selection(self) -> TimeRange | None:
        self._alive()
        if self.span is not None and self.timeline != paths.TIMELINE:
            raise ViewerError(f"the time selection is on timeline {self.timeline!r}, not {paths.TIMELINE!r}")
        return self.span

    def cursor_s(self) -> float:
        self._alive()
        return self.cursor

    def show(self, span: TimeRange | None, cursor_s: float) -> None:
        self._alive()
        self.span, self.cursor = span, cursor_s
        self.shown.append((span, cursor_s))

    def send(self, log: Any) -> None:
        self._alive()
        self.sent += 1

    def _alive(self) -> None:
        if self.gone:
            raise ViewerError("the Rerun viewer at rerun+http://127.0.0.1:1/proxy does not answer")
