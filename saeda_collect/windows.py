"""Fixed-length windows over a session, on the host clock.

A window is an index range per sensor, never a copy of frames. Windows cover
the span that every sensor covers; a window whose coverage (frames present /
frames expected at the nominal rate, at most 1) is below `min_coverage` for any sensor, or
that overlaps a recorded gap, is kept but marked low quality.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import pairwise
from typing import Protocol, TypeVar

import numpy as np
import pandas as pd

from saeda_collect.records.dataset import DEFAULT_LENGTH_S, DEFAULT_MIN_COVERAGE, DEFAULT_STRIDE_S, SensorSpan, Window, WindowParams
from saeda_collect.session.view import SessionView

# The window records live in records/dataset.py; this module is where the rest of the code takes them from.
__all__ = [
    "DEFAULT_LENGTH_S",
    "DEFAULT_MIN_COVERAGE",
    "DEFAULT_STRIDE_S",
    "SensorSpan",
    "Span",
    "Window",
    "WindowParams",
    "common_span",
    "compute_windows",
    "frame_span",
    "training_windows",
    "window_at",
    "window_at_changes",
    "window_starts",
    "windows_frame",
]


def common_span(session: SessionView) -> tuple[float, float]:
    """[start, end] seconds that every sensor covers; (0, 0) if a sensor has no frames."""
    starts, ends = [], []
    for sensor in session.sensors:
        t = session.seconds(sensor)
        if t.size == 0:
            return 0.0, 0.0
        starts.append(t[0])
        ends.append(t[-1])
    return float(max(starts)), float(min(ends))


def _gaps(session: SessionView, sensor: str) -> list[tuple[float, float]]:
    return [(g.start_s, g.end_s) for g in session.stats(sensor).gaps]


def window_starts(first: float, last: float, params: WindowParams) -> np.ndarray:
    """Start seconds of every whole window inside [first, last]; empty when the span is too short."""
    if last - first < params.length_s:
        return np.zeros(0)
    # The epsilon keeps a window that ends exactly on `last` despite float rounding.
    n = int(np.floor((last - first - params.length_s) / params.stride_s + 1e-9)) + 1
    return first + params.stride_s * np.arange(n)


def compute_windows(session: SessionView, params: WindowParams = WindowParams()) -> list[Window]:
    """Every window of the session, in time order, ids 0, 1, 2, ...

    Per sensor a window holds the frames that arrived in [start, end) and their
    coverage: frames present / (length_s * nominal fps). A window is low quality
    (kept, with reasons) where any sensor's coverage is below `min_coverage` or a
    recorded gap (session.stats(sensor).gaps) overlaps it.
    """
    seconds = {s: session.seconds(s) for s in session.sensors}
    fps = {s: session.fps(s) for s in session.sensors}
    gaps = {s: _gaps(session, s) for s in session.sensors}
    windows = []
    for i, start in enumerate(window_starts(*common_span(session), params)):
        end = start + params.length_s
        spans, reasons = {}, []
        for sensor, t in seconds.items():
            spans[sensor] = frame_span(t, start, end, params.length_s * fps[sensor])
            reasons += _problems(sensor, spans[sensor], gaps[sensor], start, end, params.min_coverage)
        windows.append(Window(i, round(float(start), 6), round(float(end), 6), spans, bool(reasons), tuple(reasons)))
    return windows


def frame_span(t: np.ndarray, start: float, end: float, expected: float) -> SensorSpan:
    """The frames (stamps `t` in seconds, sorted) that arrived in [start, end), and their
    coverage against `expected` frames (used by curation and by the live robot alike).
    Coverage is capped at 1: a frame more than expected is stamp jitter at a window's
    edge, not more data (docs/decisions.md, D-09)."""
    lo, hi = np.searchsorted(t, [start, end], side="left")
    return SensorSpan(int(lo), int(hi), round(min(1.0, float((hi - lo) / expected)), 4))


def _problems(sensor: str, span: SensorSpan, gaps: list[tuple[float, float]], start: float, end: float, min_coverage: float) -> list[str]:
    problems = []
    if span.coverage < min_coverage:
        problems.append(f"{sensor} coverage {span.coverage:.2f} < {min_coverage}")
    problems += [f"{sensor} gap {g0:.2f}..{g1:.2f} s" for g0, g1 in gaps if g0 < end and g1 > start]
    return problems


def training_windows(windows: list[Window], *, include_low_quality: bool = False) -> list[Window]:
    """The windows a model trains on: low-quality ones are left out unless asked for."""
    return [w for w in windows if include_low_quality or not w.low_quality]


class Span(Protocol):
    @property
    def start_s(self) -> float: ...

    @property
    def end_s(self) -> float: ...


SpanT = TypeVar("SpanT", bound=Span)


def window_at(windows: Sequence[SpanT], t_s: float) -> SpanT | None:
    """The window under time `t_s` (seconds from session start): of the windows holding it
    (they overlap), the one whose middle is nearest, the later one half way between two
    middles; None where no window holds it. `saeda label here` and the review's "window
    under cursor" panel both decide by it."""
    holding = [w for w in windows if w.start_s <= t_s < w.end_s]
    return min(holding, key=lambda w: (abs((w.start_s + w.end_s) / 2 - t_s), -w.start_s), default=None)


def window_at_changes(windows: Sequence[Span]) -> list[float]:
    """Every time from which `window_at` (or the set of windows holding the time) may
    change: window bounds and the points half way between two overlapping windows' middles."""
    times = {w.start_s for w in windows} | {w.end_s for w in windows}
    ordered = sorted(windows, key=lambda w: w.start_s)
    for a, b in pairwise(ordered):
        if b.start_s < a.end_s:
            times.add((a.start_s + a.end_s + b.start_s + b.end_s) / 4)
    return sorted(times)


def windows_frame(windows: list[Window]) -> pd.DataFrame:
    """One row per window: window, start_s, end_s, low_quality, reasons, and per sensor start/stop/coverage."""
    rows = []
    for w in windows:
        row = {"window": w.id, "start_s": w.start_s, "end_s": w.end_s, "low_quality": w.low_quality, "reasons": "; ".join(w.reasons)}
        for sensor, span in w.spans.items():
            row[f"{sensor}_start"] = span.start
            row[f"{sensor}_stop"] = span.stop
            row[f"{sensor}_coverage"] = span.coverage
        rows.append(row)
    return pd.DataFrame(rows, columns=None if rows else ["window", "start_s", "end_s", "low_quality", "reasons"])
