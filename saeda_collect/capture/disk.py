"""Refuse to start a capture that the output folder cannot hold.

Checked before any sensor streams (with outputs.check_writable first): the
folder's free space must cover the planned duration at the uncompressed upper
bound (every frame, stamp and counter stored raw) plus a margin.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from saeda_collect.devices.base import SensorInfo
from saeda_collect.outputs import check_free_space

MARGIN = 1.1  # 10% over the raw upper bound for metadata and filesystem blocks
MARGIN_BYTES = 16 * 2**20


def frame_bytes(info: SensorInfo) -> int:
    """Raw bytes one frame takes on disk: its data plus stamp and counter (int64 each)."""
    return math.prod(info.shape) * np.dtype(info.dtype).itemsize + 16


def bytes_needed(sensors: Mapping[str, SensorInfo], duration_s: float) -> int:
    """Upper bound of what `duration_s` seconds of capture store, margin included."""
    raw = duration_s * sum(info.fps * frame_bytes(info) for info in sensors.values())
    return int(raw * MARGIN) + MARGIN_BYTES


def check_space(out_dir: Path, sensors: Mapping[str, SensorInfo], duration_s: float | None) -> None:
    """DiskError when the free space of `out_dir` is below `bytes_needed` (nothing to check
    without a planned duration)."""
    if duration_s is not None:
        need = bytes_needed(sensors, duration_s)
        check_free_space(out_dir, f"--duration {duration_s:g} s of capture", need, "every frame stored raw, plus a margin", option="--out")
