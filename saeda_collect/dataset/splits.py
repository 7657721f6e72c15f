"""Leakage-free train/val/test splits, seeded and stratified by class.

Windows overlap in time, so two windows that share a frame must sit in the same
split. Where a class has at least `min_sessions` sessions, whole sessions are
assigned to splits. Where it has fewer (the paper's floor set is one 5-minute
session per surface), each session is cut into contiguous time blocks (edges at
window starts, as many blocks as keep the dropped windows within MAX_DROPPED), the
blocks are assigned to splits, and a window that straddles the boundary between
blocks of two different splits is dropped (windows straddling a boundary
between two blocks of the same split share no frame with another split and are
kept). Windows wholly inside different blocks cover disjoint time, hence
disjoint frames.

A session captured without a label (label None) takes no part in the
stratification: all its windows are train-split pairs, and stay train windows
when an annotator labels some of them later (so no label ever moves a session
between splits).
"""

from __future__ import annotations

import zlib
from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np

from saeda_collect.dataset import layout
from saeda_collect.dataset.repo import SplitParams
from saeda_collect.windows import Window

MODE_SESSION = "session"
MODE_BLOCK = "block"
# Share of a session's windows that block edges may drop. Three blocks (one per split)
# need two edges: at the default 5 s / 3 s windows that is 2 of the 19 windows of a
# 60 s session (10.5%), and at most 10% from 63 s on.
MAX_DROPPED = 0.10


@dataclass(frozen=True)
class SplitInput:
    session_id: str
    label: str | None  # the class the session is stratified by (its capture label); None: unlabelled, all train
    windows: list[Window]


def _rng(params: SplitParams, key: str) -> np.random.Generator:
    # One stream per class or session, so adding another class leaves this one's split as it was.
    return np.random.default_rng([params.seed, zlib.crc32(key.encode())])


def _assignment(n: int, params: SplitParams, rng: np.random.Generator) -> list[str]:
    """`n` split names in a seeded random order, every split with a non-zero fraction getting one."""
    counts = {name: int(round(n * getattr(params, name))) for name in ("val", "test")}
    for name in counts:
        if getattr(params, name) > 0:
            counts[name] = max(1, counts[name])
    train = max(n - counts["val"] - counts["test"], 1 if params.train > 0 else 0)
    names = ["train"] * train + ["val"] * counts["val"] + ["test"] * counts["test"]
    return [str(x) for x in rng.permutation(names[:n])]


def _block_splits(item: SplitInput, params: SplitParams) -> list[str]:
    windows = item.windows
    if not windows:
        return []
    starts = np.array([w.start_s for w in windows])
    # Block edges sit at window starts: a window straddles an edge only if it overlaps
    # the next one, so an edge between two splits drops ceil(length / stride) - 1 windows.
    per_edge = _per_edge(windows)
    block_split = _assignment(_n_blocks(len(windows), per_edge, params), params, _rng(params, item.session_id))
    # Each block's size is its split's fraction shared among that split's blocks: with the
    # three blocks of a short session, train still gets 70% of its windows, not a third.
    weights = [getattr(params, name) / block_split.count(name) for name in block_split]
    edge_rows = _edge_rows(len(windows), weights, per_edge)
    edges = np.append(starts[edge_rows[:-1]], windows[-1].end_s)
    splits = []
    for w in windows:
        lo = int(np.searchsorted(edges, w.start_s, side="right") - 1)
        hi = int(np.clip(np.searchsorted(edges, w.end_s, side="left") - 1, lo, len(block_split) - 1))
        touched = set(block_split[lo : hi + 1])
        splits.append(touched.pop() if len(touched) == 1 else layout.DROPPED)
    return splits


def _per_edge(windows: list[Window]) -> int:
    """Windows an edge between two splits drops: those overlapping the next block's first."""
    if len(windows) < 2:
        return 0
    stride = float(np.median(np.diff([w.start_s for w in windows])))
    return max(0, int(np.ceil((windows[0].end_s - windows[0].start_s) / stride - 1e-9)) - 1)


def _n_blocks(n: int, per_edge: int, params: SplitParams) -> int:
    """As many blocks as `params.n_blocks` allows while the edges drop at most
    MAX_DROPPED of the windows (even if every edge parts two splits), at least three
    (one per split) where every block can still keep a window (see `_edge_rows`)."""
    by_drops = 1 + int(MAX_DROPPED * n // per_edge) if per_edge else params.n_blocks
    return min((n + per_edge) // (per_edge + 1), max(3, min(params.n_blocks, by_drops)))


def _edge_rows(n: int, weights: list[float], per_edge: int) -> np.ndarray:
    """First window of each block, and n: the windows no edge can drop are shared out in
    proportion to `weights` (at least one each; `_n_blocks` leaves enough), and every
    block but the last is `per_edge` windows longer, as its edge may drop that many."""
    free = n - (len(weights) - 1) * per_edge
    kept = np.maximum(np.diff(np.round(np.cumsum([0.0, *weights]) / sum(weights) * free).astype(int)), 1)
    kept[np.argmax(kept)] -= kept.sum() - free  # what the floor of one added comes off the largest
    sizes = kept + np.r_[np.full(len(weights) - 1, per_edge), 0]
    rows: np.ndarray = np.r_[0, np.cumsum(sizes)]
    return rows


def assign_splits(items: list[SplitInput], params: SplitParams) -> tuple[dict[str, list[str]], dict[str, Any]]:
    """Split name per window of every session, and a summary (modes per class, counts, dropped)."""
    by_class: dict[str, list[SplitInput]] = {}
    splits: dict[str, list[str]] = {}
    for item in sorted(items, key=lambda i: i.session_id):
        if item.label is None:
            splits[item.session_id] = ["train"] * len(item.windows)
        else:
            by_class.setdefault(item.label, []).append(item)
    modes: dict[str, str] = {}
    for label, group in sorted(by_class.items()):
        if len(group) >= params.min_sessions:
            modes[label] = MODE_SESSION
            order = _assignment(len(group), params, _rng(params, label))
            for item, split in zip(group, order, strict=True):
                splits[item.session_id] = [split] * len(item.windows)
        else:
            modes[label] = MODE_BLOCK
            for item in group:
                splits[item.session_id] = _block_splits(item, params)
    counts = Counter(s for per_session in splits.values() for s in per_session)
    summary = {
        "modes": modes,
        "dropped_windows": counts.pop(layout.DROPPED, 0),
        "windows": {name: counts.get(name, 0) for name in layout.SPLITS},
    }
    return splits, summary
