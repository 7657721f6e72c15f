"""What the frames say about the surface, per short time bin: the series change points are found in.

Each sensor's frames are read a block of chunks at a time (bounded memory, whatever the
session's length), reduced to a few numbers per frame, and averaged per BIN_S bin of the
span every sensor covers (the windowed span). A sensor with invalid codes (the lidar's
depth) gives its valid fraction, the median and spread of its valid depth and a spatial
roughness (mean absolute step between neighbouring valid pixels, along rows and along
columns); any other sensor (the radar's power) its mean, spread, top-decile mean and the
power-weighted centroid and spread along its last axis (range). No model is needed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from saeda_collect.session.view import SessionView
from saeda_collect.windows import common_span

BIN_S = 0.5  # a few frames of each sensor (8 lidar, 4 radar): noise averages, a boundary stays sharp
BLOCK_FRAMES = 256  # frames decoded at once, rounded to whole chunks ...
BLOCK_BYTES = 16 * 2**20  # ... and at most this many bytes of them (a block's working copies take ~6x)
DEPTH_FEATURES = ("valid_fraction", "depth_median", "depth_std", "step_across", "step_along")
POWER_FEATURES = ("power_mean", "power_std", "power_top_decile", "range_centroid", "range_spread")


@dataclass(frozen=True)
class FeatureSeries:
    """Features per bin: `values[i]` (one column per name) over [start_s + i * bin_s, + bin_s)."""

    start_s: float
    bin_s: float
    values: np.ndarray  # (bins, features) float64, gaps filled from the nearest bin
    names: tuple[str, ...]

    def boundary_s(self, index: int) -> float:
        """Seconds from session start at the start of bin `index`."""
        return self.start_s + index * self.bin_s


def depth_features(frames: np.ndarray, invalid_min: int) -> np.ndarray:
    """(N, 5) DEPTH_FEATURES of depth frames (N, ..., W) whose invalid codes are >= invalid_min;
    NaN where a frame has no valid pixel."""
    frames = frames.reshape(len(frames), -1, frames.shape[-1])
    valid = frames < invalid_min
    flat, n_valid = frames.reshape(len(frames), -1), valid.reshape(len(valid), -1).sum(axis=1)
    # Valid values sort below the invalid codes: the median is the middle of the first n_valid.
    ordered = np.sort(flat, axis=1, kind="stable")
    low, high = np.maximum(n_valid - 1, 0) // 2, np.maximum(n_valid, 1) // 2
    rows = np.arange(len(flat))
    median = (ordered[rows, low].astype(np.float64) + ordered[rows, high]) / 2
    depth = frames.astype(np.float32) - median[:, None, None].astype(np.float32)  # centred: float32 keeps the mm
    with np.errstate(invalid="ignore", divide="ignore"):  # a frame with no valid pixel: NaN, filled later
        offset = _masked_mean(depth, valid)
        spread = np.sqrt(np.maximum(_masked_mean(depth**2, valid) - offset**2, 0.0))
        columns = [
            n_valid / flat.shape[1],
            np.where(n_valid > 0, median, np.nan),
            spread,
            _mean_step(depth, valid, axis=-1),
            _mean_step(depth, valid, axis=-2),
        ]
    return np.stack(columns, axis=1)


def _masked_mean(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    return (values * mask).reshape(len(values), -1).sum(axis=1) / mask.reshape(len(mask), -1).sum(axis=1)


def _mean_step(depth: np.ndarray, valid: np.ndarray, axis: int) -> np.ndarray:
    """Mean absolute step between neighbours along `axis` where both are valid."""
    if depth.shape[axis] < 2:
        return np.full(len(depth), np.nan)
    both = _ends(valid, axis, 1) & _ends(valid, axis, 0)
    return _masked_mean(np.abs(np.diff(depth, axis=axis)), both)


def _ends(values: np.ndarray, axis: int, first: int) -> np.ndarray:
    """values without its first (first=1) or last (first=0) element along axis."""
    index = [slice(None)] * values.ndim
    index[axis] = slice(1, None) if first else slice(None, -1)
    return values[tuple(index)]


def power_features(frames: np.ndarray) -> np.ndarray:
    """(N, 5) POWER_FEATURES of power frames (N, ..., R), R the last axis (range bins)."""
    power = frames.reshape(len(frames), -1, frames.shape[-1]).astype(np.float32)
    flat = power.reshape(len(power), -1)
    top = max(1, flat.shape[1] // 10)
    profile = power.mean(axis=1)  # (N, R)
    bins = np.arange(profile.shape[1], dtype=np.float32)
    total = profile.sum(axis=1) + 1e-9
    centroid = (profile * bins).sum(axis=1) / total
    spread = np.sqrt((profile * (bins - centroid[:, None]) ** 2).sum(axis=1) / total)
    top_mean = np.partition(flat, flat.shape[1] - top, axis=1)[:, -top:].mean(axis=1)
    return np.stack([flat.mean(axis=1), flat.std(axis=1), top_mean, centroid, spread], axis=1)


def session_features(session: SessionView, *, bin_s: float = BIN_S) -> FeatureSeries:
    """Every sensor's features per bin over the span all sensors cover; empty where it is shorter than a bin."""
    first, last = common_span(session)
    n_bins = max(0, math.floor((last - first) / bin_s))
    columns, names = [], []
    for sensor in session.sensors:
        invalid_min = session.info(sensor).invalid_min
        own = DEPTH_FEATURES if invalid_min is not None else POWER_FEATURES
        columns.append(_binned(session, sensor, invalid_min, first, bin_s, n_bins))
        names += [f"{sensor}.{name}" for name in own]
    values = np.concatenate(columns, axis=1) if columns else np.zeros((n_bins, 0))
    return FeatureSeries(first, bin_s, _filled(values), tuple(names))


def _binned(session: SessionView, sensor: str, invalid_min: int | None, first: float, bin_s: float, n_bins: int) -> np.ndarray:
    """Mean features of the sensor's frames per bin, NaN in a bin holding none."""
    width = len(DEPTH_FEATURES if invalid_min is not None else POWER_FEATURES)
    sums, counts = np.zeros((n_bins, width)), np.zeros(n_bins)
    seconds, frames = session.seconds(sensor), session.frames(sensor)
    block = _block_frames(frames)
    for start in range(0, len(seconds), block):
        stop = min(len(seconds), start + block)
        bins = np.floor((seconds[start:stop] - first) / bin_s).astype(np.int64)
        inside = (bins >= 0) & (bins < n_bins)
        if not inside.any():
            continue
        data = np.asarray(frames[start:stop])
        data = data.reshape(len(data), 1, -1) if data.ndim < 3 else data
        features = depth_features(data, invalid_min) if invalid_min is not None else power_features(data)
        ok = inside & np.isfinite(features).all(axis=1)
        np.add.at(sums, bins[ok], features[ok])
        np.add.at(counts, bins[ok], 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return sums / counts[:, None]


def _block_frames(frames: Any) -> int:
    """Frames to decode at once: whole chunks where they fit BLOCK_BYTES, else as many frames as fit."""
    frame_bytes = max(1, int(np.prod(frames.shape[1:], dtype=np.int64)) * np.dtype(frames.dtype).itemsize)
    block = max(1, min(BLOCK_FRAMES, BLOCK_BYTES // frame_bytes))
    chunk = int(frames.chunks[0]) if frames.ndim else 1
    return block // chunk * chunk if block >= chunk else block


def _filled(values: np.ndarray) -> np.ndarray:
    """Bins without frames (a gap, a lost sensor) take the nearest earlier bin's values, else the next's;
    a feature never measured is dropped to zero (it then carries no change)."""
    if values.size == 0:
        return values
    return pd.DataFrame(values).ffill().bfill().fillna(0.0).to_numpy(dtype=np.float64)
