"""Per-modality statistics of the train split, over valid pixels only.

Frames are integers (lidar uint16 mm, radar uint8 power), so a histogram of
every valid pixel gives exact mean, std, min, max and quantiles in one pass.
Values at or above a sensor's `invalid_min` (session/semantics.py; the HPS-3D's
codes >= 65300) mark invalid pixels and are left out. Every train window counts,
labelled or not: the statistics describe the frames a model is trained on.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import zarr

from saeda_collect.dataset import layout
from saeda_collect.progress import SILENT, Progress
from saeda_collect.records.dataset import ModalityStats
from saeda_collect.records.session import SessionRecord
from saeda_collect.session import layout as session_layout
from saeda_collect.session.nodes import array_at, read_rows
from saeda_collect.windows import Window

QUANTILES = {"q01": 0.01, "q50": 0.50, "q99": 0.99}


def frame_ranges(windows: list[Window], splits: list[str], sensor: str, split: str = "train") -> list[tuple[int, int]]:
    """Merged [start, stop) frame ranges of `sensor` covered by the windows of `split`."""
    spans = sorted((w.spans[sensor].start, w.spans[sensor].stop) for w, s in zip(windows, splits, strict=True) if s == split)
    merged: list[list[int]] = []
    for lo, hi in spans:
        if merged and lo <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], hi)
        else:
            merged.append([lo, hi])
    return [(lo, hi) for lo, hi in merged]


class _Histogram:
    """Counts of each integer pixel value seen so far."""

    def __init__(self) -> None:
        self.counts = np.zeros(0, dtype=np.int64)
        self.frames = 0
        self.invalid = 0

    def add(self, frames: np.ndarray, invalid_min: int | None) -> None:
        if not np.issubdtype(frames.dtype, np.integer) or frames.min(initial=0) < 0:
            raise TypeError(f"statistics need non-negative integer frames, got {frames.dtype}")
        values = frames.ravel()
        if invalid_min is not None:
            valid = values < invalid_min
            self.invalid += int(values.size - valid.sum())
            values = values[valid]
        counts = np.bincount(values, minlength=self.counts.size)
        if self.counts.size < counts.size:
            self.counts = np.pad(self.counts, (0, counts.size - self.counts.size))
        self.counts += counts
        self.frames += frames.shape[0]

    def summary(self) -> dict[str, Any]:
        n = int(self.counts.sum())
        if n == 0:
            return {"n_frames": self.frames, "n_pixels": 0, "n_invalid": self.invalid}
        values = np.arange(self.counts.size, dtype=np.float64)
        mean = float((values * self.counts).sum() / n)
        var = float((self.counts * (values - mean) ** 2).sum() / n)
        nonzero = np.flatnonzero(self.counts)
        cdf = np.cumsum(self.counts) / n
        out = {"n_frames": self.frames, "n_pixels": n, "n_invalid": self.invalid, "mean": mean, "std": var**0.5}
        out.update({"min": float(nonzero[0]), "max": float(nonzero[-1])})
        out.update({k: float(np.searchsorted(cdf, q)) for k, q in QUANTILES.items()})
        return out


def train_stats(
    sessions: dict[str, tuple[zarr.Group, SessionRecord, list[Window], list[str]]],
    progress: Progress = SILENT,
) -> dict[str, ModalityStats]:
    """Statistics per modality over the train windows of every session (each frame once,
    though windows overlap).

    `sessions` maps id -> (session group, its session record, windows, split per window).
    """
    work = [
        (group, record.sensors[sensor], sensor, frame_ranges(windows, splits, sensor))
        for _, (group, record, windows, splits) in sorted(sessions.items())
        for sensor in sorted(record.sensors)
    ]
    advance = progress.task("statistics of the train split", sum(hi - lo for *_, ranges in work for lo, hi in ranges))
    hists: dict[str, _Histogram] = {}
    for group, semantics, sensor, ranges in work:
        frames = array_at(group, layout.array_key(sensor, session_layout.FRAMES))
        for lo, hi in ranges:
            for start in range(lo, hi, 512):
                block = read_rows(frames, start, min(start + 512, hi))
                hists.setdefault(semantics.modality, _Histogram()).add(block, semantics.invalid_min)
                advance(len(block))
    return {kind: ModalityStats.from_json(h.summary()) for kind, h in sorted(hists.items())}
