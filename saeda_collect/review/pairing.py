"""Pair each frame of one sensor with the nearest frame of another, within a slop.

The two sensors run free at different rates (radar 8 fps, lidar 17 fps) on one
host clock, so "the lidar frame that goes with radar frame i" is the lidar frame
whose arrival time is nearest, provided it is no further than `slop_s` away.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

UNPAIRED = -1
# Stamps are whole ns and become float seconds: a partner exactly at the slop must not miss by rounding.
_TOLERANCE_S = 1e-6


@dataclass(frozen=True)
class Pairing:
    """For every frame i of the first sensor: its partner's index (or UNPAIRED) and offset.

    `partner[i]` is an index into the second sensor's frames, `offset_s[i]` is
    partner time minus own time in seconds (NaN where unpaired), `nearest[i]` the
    nearest frame even when it lies beyond the slop (UNPAIRED only if the other
    sensor has no frames).
    """

    partner: np.ndarray  # (N,) int64
    offset_s: np.ndarray  # (N,) float64
    nearest: np.ndarray  # (N,) int64
    nearest_offset_s: np.ndarray  # (N,) float64
    slop_s: float

    @property
    def n_paired(self) -> int:
        return int(np.count_nonzero(self.partner != UNPAIRED))


def default_slop_s(partner_fps: float) -> float:
    """Half the partner's frame period: the widest slop at which no partner frame is skipped."""
    return 0.5 / partner_fps


def pair_nearest(own_s: np.ndarray, other_s: np.ndarray, slop_s: float) -> Pairing:
    """Nearest `other_s` frame for each `own_s` frame (both sorted, seconds); ties go to the earlier."""
    own_s = np.asarray(own_s, dtype=np.float64)
    other_s = np.asarray(other_s, dtype=np.float64)
    n = own_s.size
    if other_s.size == 0:
        none = np.full(n, UNPAIRED, dtype=np.int64)
        nan = np.full(n, np.nan)
        return Pairing(none, nan, none.copy(), nan.copy(), slop_s)
    right = np.clip(np.searchsorted(other_s, own_s, side="left"), 0, other_s.size - 1)
    left = np.clip(right - 1, 0, other_s.size - 1)
    take_left = np.abs(own_s - other_s[left]) <= np.abs(other_s[right] - own_s)
    nearest = np.where(take_left, left, right).astype(np.int64)
    nearest_offset = other_s[nearest] - own_s
    ok = np.abs(nearest_offset) <= slop_s + _TOLERANCE_S
    partner = np.where(ok, nearest, UNPAIRED).astype(np.int64)
    offset = np.where(ok, nearest_offset, np.nan)
    return Pairing(partner, offset, nearest, nearest_offset, slop_s)
