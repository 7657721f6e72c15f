"""Frames of a dataset version decoded once into memory-mapped .npy files, for fast random window reads.

Reading a window from the dataset decodes every chunk it touches (about 11 zstd chunks
for a 5 s window: 105 windows/s against 3227/s from in-memory arrays). With a cache
folder, a session's frames are decoded once, streamed chunk batch by chunk batch into
`FOLDER/<content key>/<session>/<sensor>.npy` (written under a temporary name, renamed
when complete) and memory-mapped; a window is then a slice of the map. The content key
is the version's Icechunk snapshot id (or its pack's sha256), so a new version is a new
entry and an entry never goes stale.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import zarr

from saeda_collect.dataset.integrity import batches
from saeda_collect.outputs import written_whole


def mapped_frames(folder: Path, content_key: str, session_id: str, sensor: str, array: zarr.Array[Any]) -> np.ndarray:
    """`array` (one sensor's frames of one session) as a read-only memory map under `folder`."""
    path = folder / content_key / session_id / f"{sensor}.npy"
    if not _matches(path, array):
        _write(path, array)
    frames: np.ndarray = np.load(path, mmap_mode="r", allow_pickle=False)  # a .npy file loads as one array
    return frames


def _matches(path: Path, array: zarr.Array[Any]) -> bool:
    try:
        mapped: np.ndarray = np.load(path, mmap_mode="r", allow_pickle=False)
    except (OSError, ValueError):
        return False
    return mapped.shape == array.shape and mapped.dtype == array.dtype


def _write(path: Path, array: zarr.Array[Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with written_whole(path) as tmp:
        out = np.lib.format.open_memmap(tmp, mode="w+", dtype=array.dtype, shape=array.shape)
        for start, rows in batches(array):
            out[start : start + len(rows)] = rows
        out.flush()
