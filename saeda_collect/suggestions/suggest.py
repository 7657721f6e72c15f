"""Suggestions for one session: segments between its change points, labelled by a trained
run where one is given, and the windows to check first.

Check order: first, per change point, the window centred nearest it (it shows both
surfaces, and checking it shows the windows overlapping it); then, with a run, the
windows whose prediction disagrees with their segment's label, then the run's least
confident tenth, lowest first. A window is listed once, and after the edges a window
overlapping one already listed is left out (it is seen with it).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise

from saeda_collect.errors import ConfigError
from saeda_collect.session.view import SessionView
from saeda_collect.suggestions.changes import ChangeSearch, change_points
from saeda_collect.suggestions.features import session_features
from saeda_collect.suggestions.segments import Segment, Suggestions
from saeda_collect.windows import Span

LEAST_CONFIDENT_SHARE = 0.1
EDGE, DISAGREES, LOW_CONFIDENCE = "edge", "disagrees with its segment", "low confidence"
ALIGN_S = 1e-3  # a run's window and the session's are the same window within this


@dataclass(frozen=True)
class WindowPrediction:
    """A trained run's prediction for one window (what a `saeda.window_predictors` entry point returns)."""

    start_s: float
    end_s: float
    label: str
    confidence: float | None = None  # the softmax maximum of a classifier; None for regression


def suggest(
    session: SessionView,
    windows: Sequence[Span],
    *,
    predictions: Sequence[WindowPrediction] | None = None,
    run: str | None = None,
    search: ChangeSearch = ChangeSearch(),
) -> Suggestions:
    """The suggestions for `session` whose windows (in time order, ids their positions) are `windows`."""
    if not windows:  # shorter than one window: nothing to label, nothing to suggest
        return Suggestions(session.session_id, (), (), run, search.describe())
    series = session_features(session)
    details = {"features": list(series.names), "bin_s": series.bin_s, **search.describe()}
    changes = change_points(series, search)
    bounds = [series.start_s, *changes, max(series.boundary_s(len(series.values)), windows[-1].end_s)]
    per_window = None if predictions is None else aligned(windows, predictions, run)
    segments = tuple(_segment(a, b, windows, per_window) for a, b in pairwise(bounds))
    order, why = _check_order(windows, changes, segments, per_window)
    return Suggestions(session.session_id, segments, tuple(order), run, details, tuple(why))


def aligned(windows: Sequence[Span], predictions: Sequence[WindowPrediction], run: str | None) -> list[WindowPrediction]:
    """The prediction of each window; ConfigError where the run's windows are not the session's."""
    by_start = {round(p.start_s / ALIGN_S): p for p in predictions}
    out = []
    for i, w in enumerate(windows):
        p = by_start.get(round(w.start_s / ALIGN_S))
        if p is None or abs(p.end_s - w.end_s) > ALIGN_S:
            who = f"the run {run}" if run else "the predictions"
            raise ConfigError(
                f"{who} cover other windows than these: window {i} ({w.start_s:.3f}-{w.end_s:.3f} s) has no prediction; "
                "use a run trained on windows of the same length and stride"
            )
        out.append(p)
    return out


def _segment(start_s: float, end_s: float, windows: Sequence[Span], per_window: list[WindowPrediction] | None) -> Segment:
    if per_window is None:
        return Segment(start_s, end_s)
    inside = _inside(windows, start_s, end_s)
    if not inside:
        return Segment(start_s, end_s)
    votes = Counter(per_window[i].label for i in inside)
    label = max(votes, key=lambda name: (votes[name], -min(i for i in inside if per_window[i].label == name)))
    confidences = [c for c in (per_window[i].confidence for i in inside) if c is not None]
    return Segment(start_s, end_s, label, sum(confidences) / len(confidences) if confidences else None)


def _inside(windows: Sequence[Span], start_s: float, end_s: float) -> list[int]:
    """Windows lying wholly inside [start_s, end_s], else those whose middle does (a segment shorter than a window)."""
    whole = [i for i, w in enumerate(windows) if w.start_s >= start_s - ALIGN_S and w.end_s <= end_s + ALIGN_S]
    return whole or [i for i, w in enumerate(windows) if start_s <= (w.start_s + w.end_s) / 2 < end_s]


def _check_order(
    windows: Sequence[Span], changes: list[float], segments: tuple[Segment, ...], per_window: list[WindowPrediction] | None
) -> tuple[list[int], list[str]]:
    order: list[int] = []
    why: list[str] = []

    def add(i: int, reason: str) -> None:
        seen = i in order if reason == EDGE else any(_overlap(windows[i], windows[j]) for j in order)  # itself included
        if not seen:
            order.append(i)
            why.append(reason)

    for change in changes:
        straddling = [i for i, w in enumerate(windows) if w.start_s < change < w.end_s]
        if straddling:
            add(min(straddling, key=lambda i: abs((windows[i].start_s + windows[i].end_s) / 2 - change)), EDGE)
    if per_window is not None:
        for i in _disagreeing(windows, segments, per_window):
            add(i, DISAGREES)
        rated = sorted((p.confidence, i) for i, p in enumerate(per_window) if p.confidence is not None)
        for _, i in rated[: max(1, math.ceil(LEAST_CONFIDENT_SHARE * len(rated)))] if rated else ():
            add(i, LOW_CONFIDENCE)
    return order, why


def _disagreeing(windows: Sequence[Span], segments: tuple[Segment, ...], per_window: list[WindowPrediction]) -> list[int]:
    """Windows predicted otherwise than their segment's label, least confident first."""
    out = []
    for segment in segments:
        out += [
            i
            for i in _inside(windows, segment.start_s, segment.end_s)
            if segment.label is not None and per_window[i].label != segment.label
        ]
    return sorted(out, key=lambda i: (per_window[i].confidence if per_window[i].confidence is not None else 0.0, i))


def _overlap(a: Span, b: Span) -> bool:
    return a.start_s < b.end_s and b.start_s < a.end_s
