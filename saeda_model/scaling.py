"""Input scaling to [0, 1] and shape matching between domains.

The reconstruction loss is binary cross-entropy, which needs inputs in [0, 1]
(paper section II-B), so every method scales each domain with per-channel
statistics of its TRAINING data and clips anything outside. Radar and lidar
frames carry outliers (saturated bins, invalid depth codes), hence the robust
quantile option.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from saeda_model.rows import Rows, chunks

SCALING_METHODS = ("minmax", "quantile")
# Values per channel the quantiles are computed over (32 MB of float64 per channel);
# the simulated floor set's largest domain has 1.4 M, so its statistics are exact.
QUANTILE_VALUES = 1 << 22


@dataclass(frozen=True)
class Scaler:
    """Per-channel affine map of (N, C, H, W) images onto [0, 1], clipped."""

    low: tuple[float, ...]
    high: tuple[float, ...]

    @classmethod
    def fit(
        cls, images: np.ndarray | Rows | Sequence[np.ndarray | Rows], method: str = "minmax", quantiles: tuple[float, float] = (0.01, 0.99)
    ) -> Scaler:
        """Statistics per channel over every image of `images` (an array, `Rows`, or a list
        of them of one shape), read a block at a time: min/max, or the given quantiles
        ("quantile"; over evenly spaced rows beyond QUANTILE_VALUES values per channel)."""
        if method not in SCALING_METHODS:
            raise ValueError(f"scaling {method!r}: use one of {', '.join(SCALING_METHODS)}")
        parts = [images] if isinstance(images, np.ndarray | Rows) else list(images)
        if method == "minmax":
            low, high = _minmax(parts)
        else:
            flat = _channels(np.concatenate(list(_quantile_sample(parts))))
            low, high = np.nanquantile(flat, quantiles[0], axis=1), np.nanquantile(flat, quantiles[1], axis=1)
        low, high = np.nan_to_num(low), np.nan_to_num(high)
        return cls(tuple(map(float, low)), tuple(map(float, high)))

    def transform(self, X: np.ndarray) -> np.ndarray:
        """float32 copy of X scaled into [0, 1]; non-finite values map to 0."""
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 4 or X.shape[1] != len(self.low):
            raise ValueError(f"images of shape {X.shape}: expected (N, {len(self.low)}, H, W) like the training data")
        low = np.asarray(self.low).reshape(1, -1, 1, 1)
        span = np.asarray(self.high).reshape(1, -1, 1, 1) - low
        # A constant channel carries no information: map it to 0 instead of dividing by 0.
        span = np.where(span > 0, span, np.inf)
        out = np.clip((X - low) / span, 0.0, 1.0)
        return np.nan_to_num(out, nan=0.0).astype(np.float32)

    def to_dict(self) -> dict[str, Any]:
        return {"low": list(self.low), "high": list(self.high)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Scaler:
        return cls(tuple(float(v) for v in d["low"]), tuple(float(v) for v in d["high"]))


def _channels(X: np.ndarray) -> np.ndarray:
    """(C, values) float64 with non-finite values as NaN (left out of the statistics)."""
    flat = np.moveaxis(np.asarray(X), 1, 0).reshape(X.shape[1], -1).astype(np.float64, copy=True)
    flat[~np.isfinite(flat)] = np.nan  # in place, on our own copy
    return flat


def _minmax(parts: Sequence[np.ndarray | Rows]) -> tuple[np.ndarray, np.ndarray]:
    low = high = np.full(parts[0].shape[1], np.nan)
    for part in parts:
        for block in chunks(part):
            flat = _channels(block)
            with warnings.catch_warnings():  # a block with one channel all invalid
                warnings.simplefilter("ignore", RuntimeWarning)
                low, high = np.fmin(low, np.nanmin(flat, axis=1)), np.fmax(high, np.nanmax(flat, axis=1))
    return low, high


def _quantile_sample(parts: Sequence[np.ndarray | Rows]) -> Iterator[np.ndarray]:
    """Every row of `parts`, or evenly spaced rows when they hold more than
    QUANTILE_VALUES values per channel (exact quantiles need them all in memory)."""
    total = sum(len(p) for p in parts)
    per_row = int(np.prod(parts[0].shape[2:]))
    step = max(1, -(-total * per_row // QUANTILE_VALUES))
    for part in parts:
        if step == 1:
            yield from chunks(part)
        else:
            yield part[np.arange(0, len(part), step)]


def match_shape(x: torch.Tensor, shape: tuple[int, int, int]) -> torch.Tensor:
    """Map (N, C, H, W) images onto (N, C', H', W'): bilinear resize of H, W; channels
    matched by averaging to one and repeating it C' times (when C != C').

    The no-adaptation reference (SourceOnly) feeds target images through a source
    model this way; it keeps the spatial layout and the overall intensity and invents
    nothing else.
    """
    c, h, w = shape
    if x.shape[-2:] != (h, w):
        x = F.interpolate(x, size=(h, w), mode="bilinear", align_corners=False)
    if x.shape[1] != c:
        x = x.mean(dim=1, keepdim=True).expand(-1, c, -1, -1).contiguous()
    return x
