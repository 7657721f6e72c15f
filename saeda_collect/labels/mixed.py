"""Windows that straddle a change of label: `mixed`, kept out of training as labels.

A robot crosses surfaces within one recording, and a window across the change shows
two floors. Annotators label each surface's extent (every window wholly inside a
selection), which leaves the windows across a change unlabelled. Such a window (no
label of its own, between two labelled windows of different labels, every window of
its run overlapping one of them) is `mixed`: counted as done, never used as a label nor
scored, still a pair (both sensors at the same moments). Majority labels would train
each of them as the surface covering more of it: a label wrong for up to half its frames.
A run of unlabelled windows reaching past both neighbours is work left, not a change.
"""

from __future__ import annotations

from collections.abc import Sequence

from saeda_collect.windows import Span

MIXED = "mixed"  # what the review and the pad show for such a window (never a stored label)
LABEL_POLICY = MIXED  # a dataset version records it: windows across a change are pairs only, never a label or a score


def mixed_windows(windows: Sequence[Span], labels: Sequence[str | None]) -> set[int]:
    """Indexes of the mixed windows among `windows` (in time order, `labels[i]` that of windows[i])."""
    mixed: set[int] = set()
    i = 0
    while i < len(windows):
        if labels[i] is not None:
            i += 1
            continue
        run_end = i
        while run_end < len(windows) and labels[run_end] is None:
            run_end += 1
        if _across_a_change(windows, labels, i, run_end):
            mixed.update(range(i, run_end))
        i = run_end
    return mixed


def _across_a_change(windows: Sequence[Span], labels: Sequence[str | None], first: int, stop: int) -> bool:
    """Whether the unlabelled run windows[first:stop] lies between two other labels it overlaps."""
    if first == 0 or stop == len(windows) or labels[first - 1] == labels[stop]:
        return False
    before, after = windows[first - 1], windows[stop]
    return all(w.start_s < before.end_s or w.end_s > after.start_s for w in windows[first:stop])
