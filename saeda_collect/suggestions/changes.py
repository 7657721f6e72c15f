"""Where the surface changes: change points of a session's feature series, no model needed.

Kernel change-point detection (ruptures' KernelCPD: PELT over a Gaussian-kernel cost,
its bandwidth by the median heuristic) on the features z-scored over the span searched,
with a penalty of PENALTY x ln(bins): a rule that needs no number of changes. A surface
that differs little from its neighbours hides behind the large contrasts of a session
(leather beside tiles, in a session that also crosses thick carpet), so every segment
found is searched again, z-scored on its own, until a pass finds nothing new (at most
PASSES). PENALTY and the passes were calibrated on SIMULATED route sessions:
`python tools/bench_annotation.py --calibrate` (docs/decisions.md, D-14).

A span longer than MAX_BINS is searched on bins averaged MAX_BINS-wise (the kernel
search holds a bins x bins matrix), and each change it finds is placed again at full
resolution among the bins around it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import pairwise
from typing import Any

import numpy as np

from saeda_collect.suggestions.features import FeatureSeries

PENALTY = 1.5  # x ln(bins searched); calibrated, see the module docstring
PASSES = 3
MIN_SEGMENT_S = 5.0  # one window: a shorter segment holds no whole window to label
MAX_BINS = 1200  # 10 minutes of 0.5 s bins: the kernel matrix stays ~12 MB


@dataclass(frozen=True)
class ChangeSearch:
    """How change points are searched (the defaults are the calibrated ones)."""

    penalty: float = PENALTY
    passes: int = PASSES
    min_segment_s: float = MIN_SEGMENT_S

    def describe(self) -> dict[str, object]:
        return {
            "method": "ruptures KernelCPD (rbf, median-heuristic bandwidth), PELT",
            "penalty": f"{self.penalty:g} x ln(bins)",
            "passes": self.passes,
            "min_segment_s": self.min_segment_s,
        }


def change_points(series: FeatureSeries, search: ChangeSearch = ChangeSearch()) -> list[float]:
    """Seconds from session start at which the features change, in time order."""
    min_bins = max(2, math.ceil(search.min_segment_s / series.bin_s))
    bounds, fresh = {0, len(series.values)}, [(0, len(series.values))]
    for _ in range(search.passes):
        split = []  # the segments this pass cut, in their new pieces: the next pass searches those only
        for start, stop in fresh:
            cuts = [start + b for b in _search(series.values[start:stop], search.penalty, min_bins)]
            if cuts:
                edges = [start, *cuts, stop]
                split += list(pairwise(edges))
                bounds.update(cuts)
        if not split:
            break
        fresh = split
    return [round(series.boundary_s(b), 3) for b in sorted(bounds)[1:-1]]


def _search(values: np.ndarray, penalty: float, min_bins: int) -> list[int]:
    """Change indexes (a new segment starts there) within `values`, none where it cannot hold two segments."""
    if len(values) < 2 * min_bins:
        return []
    factor = max(1, math.ceil(len(values) / MAX_BINS))
    coarse = _averaged(values, factor)
    z = _standardised(coarse)
    if len(z) < 2 * max(1, min_bins // factor) or z.shape[1] == 0:
        return []
    algo = _kernel_search(min_bins // factor).fit(z)
    found = [int(b) * factor for b in algo.predict(pen=penalty * math.log(len(z)))[:-1]]
    return found if factor == 1 else [_placed(values, b, factor) for b in found]


def _averaged(values: np.ndarray, factor: int) -> np.ndarray:
    if factor == 1:
        return values
    stop = len(values) // factor * factor
    head = values[:stop].reshape(-1, factor, values.shape[1]).mean(axis=1)
    return head if stop == len(values) else np.vstack([head, values[stop:].mean(axis=0)])


def _standardised(values: np.ndarray) -> np.ndarray:
    """z-scores over these bins; a feature constant here carries no change and is left out."""
    spread = values.std(axis=0)
    keep = spread > 1e-12 * np.maximum(1.0, np.abs(values).max(axis=0))
    return (values[:, keep] - values[:, keep].mean(axis=0)) / spread[keep]


def _placed(values: np.ndarray, coarse_index: int, factor: int) -> int:
    """A change found on averaged bins placed again at full resolution: the best single
    split of the 4 x factor bins around it."""
    start, stop = max(0, coarse_index - 2 * factor), min(len(values), coarse_index + 2 * factor)
    z = _standardised(values[start:stop])
    if stop - start < 4 or z.shape[1] == 0:
        return coarse_index
    return start + int(_kernel_search(2).fit(z).predict(n_bkps=1)[0])


def _kernel_search(min_bins: int) -> Any:
    import ruptures  # scipy underneath: imported only when a session is searched, not by every command

    return ruptures.KernelCPD(kernel="rbf", min_size=max(1, min_bins))
