"""Suggested segments of one session and the order of windows to check.

A segment runs between two suggested change points (or a session end); a window lying
wholly inside it is labelled with it. `check_order` lists window ids most worth a look
first (segment edges, a run's least confident windows), each once.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class Segment:
    start_s: float
    end_s: float
    label: str | None = None  # a trained run's majority label of its windows
    confidence: float | None = None  # that run's mean confidence over them

    def holds(self, t_s: float) -> bool:
        return self.start_s <= t_s < self.end_s


@dataclass(frozen=True)
class Suggestions:
    session_id: str
    segments: tuple[Segment, ...]
    check_order: tuple[int, ...] = ()
    run: str | None = None  # the run that labelled the segments
    details: dict[str, Any] = field(default_factory=dict)  # how they were found (features, penalty)
    check_why: tuple[str, ...] = ()  # why each window of check_order is there (edge, low confidence, ...)

    @property
    def change_points_s(self) -> tuple[float, ...]:
        return tuple(s.start_s for s in self.segments[1:])

    def segment_at(self, t_s: float) -> Segment | None:
        """The segment holding `t_s` (the last one also holds its end)."""
        for segment in self.segments:
            if segment.holds(t_s):
                return segment
        last = self.segments[-1] if self.segments else None
        return last if last is not None and t_s == last.end_s else None
