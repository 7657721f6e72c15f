"""Refuse to start a capture that the output folder cannot hold.

Checked before any sensor streams: the folder must be writable and its free
space must cover the planned duration at the uncompressed upper bound (every
frame, stamp and counter stored raw) plus a margin.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from saeda_collect.devices.base import SensorInfo
from saeda_collect.errors import DiskError

MARGIN = 1.1  # 10% over the raw upper bound for metadata and filesystem blocks
MARGIN_BYTES = 16 * 2**20


def frame_bytes(info: SensorInfo) -> int:
    """Raw bytes one frame takes on disk: its data plus stamp and counter (int64 each)."""
    return math.prod(info.shape) * np.dtype(info.dtype).itemsize + 16


def bytes_needed(sensors: Mapping[str, SensorInfo], duration_s: float) -> int:
    """Upper bound of what `duration_s` seconds of capture store, margin included."""
    raw = duration_s * sum(info.fps * frame_bytes(info) for info in sensors.values())
    return int(raw * MARGIN) + MARGIN_BYTES


def check_writable(out_dir: Path) -> None:
    """Create `out_dir` if needed and prove a file can be written in it."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out_dir, prefix=".saeda-write-test-"):
            pass
    except OSError as err:
        raise DiskError(f"--out {out_dir}: not writable ({err.strerror or err}); choose a folder you can write to") from err


def check_space(out_dir: Path, sensors: Mapping[str, SensorInfo], duration_s: float | None) -> None:
    """DiskError when the free space of `out_dir` is below `bytes_needed`."""
    if duration_s is None:
        return
    need = bytes_needed(sensors, duration_s)
    free = shutil.disk_usage(os.fspath(out_dir)).free
    if free < need:
        raise DiskError(
            f"--out {out_dir}: {free / 2**20:.0f} MiB free but {duration_s:g} s of capture may need up to "
            f"{need / 2**20:.0f} MiB; free space, use another folder or a shorter --duration"
        )
