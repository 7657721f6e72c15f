"""Which window needs the annotator next: unlabelled ones first, in time order from the
cursor; once none is left, the suggestions' windows to check (segment edges, a run's
least confident windows) in their own order.

An unlabelled window across a suggested change point waits until the others are done:
labelling the segments on both sides of it makes it mixed (labels/mixed.py), so it
seldom needs a key of its own."""

from __future__ import annotations

from collections.abc import Sequence

from saeda_collect.suggestions import Suggestions
from saeda_collect.windows import Window


def unlabelled(labels: Sequence[str | None], mixed: set[int]) -> list[int]:
    """Indexes of the windows with no label that lie across no change."""
    return [i for i, label in enumerate(labels) if label is None and i not in mixed]


def next_window(
    windows: Sequence[Window], todo: Sequence[int], suggestions: Suggestions | None, cursor_s: float, direction: int
) -> Window | None:
    """The window `n` (direction +1) or `p` (-1) moves to from the cursor; None when nothing needs attention."""
    if todo:
        changes = suggestions.change_points_s if suggestions else ()
        clear = [i for i in todo if not any(windows[i].start_s < c < windows[i].end_s for c in changes)]
        return _by_time(windows, clear or list(todo), cursor_s, direction)
    checks = [i for i in (suggestions.check_order if suggestions else ()) if 0 <= i < len(windows)]
    if not checks:
        return None
    here = [k for k, i in enumerate(checks) if windows[i].start_s <= cursor_s < windows[i].end_s]
    k = (here[0] + direction) % len(checks) if here else (0 if direction > 0 else len(checks) - 1)
    return windows[checks[k]]


def _by_time(windows: Sequence[Window], todo: Sequence[int], cursor_s: float, direction: int) -> Window:
    middles = sorted(todo, key=lambda i: windows[i].start_s)
    mid = [(windows[i].start_s + windows[i].end_s) / 2 for i in middles]
    if direction > 0:
        ahead = [i for i, m in zip(middles, mid, strict=True) if m > cursor_s + 1e-6]
        return windows[ahead[0] if ahead else middles[0]]
    behind = [i for i, m in zip(middles, mid, strict=True) if m < cursor_s - 1e-6]
    return windows[behind[-1] if behind else middles[-1]]
