"""Writes one session: frames buffered per sensor and flushed as whole chunks.

A single writer owns every array (Zarr loses data when two writers share a
chunk). Each flush first grows the arrays, then writes the chunk, so a process
killed at any instant leaves every chunk either whole or absent, and at most the
buffered second per sensor is lost; `saeda session repair` trims the rest.
"""

from __future__ import annotations

import copy
import getpass
import time
import uuid
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import zarr

from saeda_collect import __version__
from saeda_collect.config import RigConfig
from saeda_collect.devices.base import Frame, SensorInfo
from saeda_collect.session import layout
from saeda_collect.validation import schema_version, validate


@dataclass
class _Buffer:
    chunk_len: int
    frames: list[np.ndarray] = field(default_factory=list)
    stamps: list[int] = field(default_factory=list)
    counters: list[int] = field(default_factory=list)


def new_session_id(task: str, label: str, now: datetime) -> str:
    return f"{task}-{label}-{now.strftime('%Y%m%dT%H%M%S')}-{uuid.uuid4().hex[:6]}"


class SessionWriter:
    """Create a session folder under `out_dir`, then `add()` frames, then `close()`."""

    def __init__(
        self,
        out_dir: str | Path,
        *,
        rig: RigConfig,
        sensors: dict[str, SensorInfo],
        task: str,
        label: str,
        operator: str | None = None,
        note: str = "",
        planned_duration_s: float | None = None,
    ) -> None:
        now = datetime.now(timezone.utc)
        self.session_id = new_session_id(task, label, now)
        self.path = Path(out_dir) / self.session_id
        self.attrs: dict[str, Any] = {
            "schema": layout.SCHEMA_ID,
            "schema_version": schema_version("session"),
            "saeda_version": __version__,
            "session_id": self.session_id,
            "status": layout.STATUS_RECORDING,
            "task": task,
            "label": label,
            "operator": operator or getpass.getuser(),
            "note": note,
            "rig": rig.to_dict(),
            "clock": {
                "start_monotonic_ns": time.monotonic_ns(),
                "start_unix_ns": time.time_ns(),
                "start_iso": now.isoformat(),
            },
            "planned_duration_s": planned_duration_s,
            "sensors": {name: info.to_dict() for name, info in sensors.items()},
            "stats": {name: empty_stats() for name in sensors},
            "events": [],
        }
        validate(self.attrs, "session", str(self.path))
        self.root = zarr.open_group(self.path, mode="w-", attributes=copy.deepcopy(self.attrs))
        self._buffers: dict[str, _Buffer] = {}
        self._arrays: dict[str, dict[str, zarr.Array]] = {}
        for name, info in sensors.items():
            self._create_sensor(name, info)

    def _create_sensor(self, name: str, info: SensorInfo) -> None:
        chunk_len = layout.chunk_length(info.fps)
        group = self.root.create_group(name, attributes={"info": info.to_dict()})
        self._arrays[name] = {
            layout.FRAMES: group.create_array(
                layout.FRAMES, shape=(0, *info.shape), chunks=(chunk_len, *info.shape), dtype=info.dtype
            ),
            layout.STAMPS: group.create_array(layout.STAMPS, shape=(0,), chunks=(chunk_len,), dtype="int64"),
            layout.COUNTER: group.create_array(layout.COUNTER, shape=(0,), chunks=(chunk_len,), dtype="int64"),
        }
        self._buffers[name] = _Buffer(chunk_len)

    def add(self, sensor: str, frame: Frame) -> None:
        """Buffer one frame; a full second of frames is written as one chunk."""
        buf = self._buffers[sensor]
        buf.frames.append(frame.data)
        buf.stamps.append(frame.stamp_ns)
        buf.counters.append(frame.counter)
        if len(buf.frames) >= buf.chunk_len:
            self._flush(sensor)

    def _flush(self, sensor: str) -> None:
        buf = self._buffers[sensor]
        if not buf.frames:
            return
        arrays = self._arrays[sensor]
        start = arrays[layout.STAMPS].shape[0]
        stop = start + len(buf.frames)
        columns = {
            layout.FRAMES: np.stack(buf.frames),
            layout.STAMPS: np.asarray(buf.stamps, dtype=np.int64),
            layout.COUNTER: np.asarray(buf.counters, dtype=np.int64),
        }
        for key, array in arrays.items():
            array.resize((stop, *array.shape[1:]))
        for key, array in arrays.items():
            array[start:stop] = columns[key]
        self.attrs["stats"][sensor]["frames"] = stop
        buf.frames.clear()
        buf.stamps.clear()
        buf.counters.clear()

    def frames_written(self, sensor: str) -> int:
        return self._arrays[sensor][layout.STAMPS].shape[0]

    def update_stats(self, sensor: str, **counts: Any) -> None:
        self.attrs["stats"][sensor].update(counts)

    def add_event(self, sensor: str, kind: str, t_s: float, detail: str = "", **extra: Any) -> None:
        """Record something that happened (gap, unplug, reconnect, disk_full, ...)."""
        self.attrs["events"].append({"sensor": sensor, "kind": kind, "t_s": t_s, "detail": detail, **extra})

    def close(self, status: str = layout.STATUS_COMPLETE) -> Path:
        """Write what is buffered and the final attributes; returns the session path."""
        for sensor in self._buffers:
            self._flush(sensor)
        self.attrs["status"] = status
        self.attrs["clock"]["stop_monotonic_ns"] = time.monotonic_ns()
        validate(self.attrs, "session", str(self.path))
        # zarr keeps the dict it is given and clears it on the next put: hand it a copy.
        self.root.attrs.put(copy.deepcopy(self.attrs))
        return self.path


def empty_stats() -> dict[str, Any]:
    return {"frames": 0, "device_drops": 0, "queue_drops": 0, "crc_errors": 0, "gaps": []}
