"""Writes one session: frames buffered per sensor and flushed as whole chunks.

A single writer owns every array (Zarr loses data when two writers share a
chunk). The arrays are grown ahead of the data, `GROW_CHUNKS` chunks at a time
(one metadata write per array every few seconds instead of every second), and a
chunk is only written inside the grown shape; `close()` sets the exact shape.
So a process killed at any instant leaves every chunk either whole or absent
(each file is written to a temporary name and renamed into place), and
only the buffered frames are lost: at real time the last second per sensor,
faster than that at most MAX_BATCH_CHUNKS chunks that arrived within ~1 s.
`saeda session repair` trims the rest.

Empty chunks are written too (zarr skips all-fill-value chunks by default), so a
chunk file on disk is the proof that its frames were stored. The writer encodes
the chunks itself with each array's own codecs and writes their files itself, on
the calling thread (session/chunks.py), and stores a grown shape by writing the
array's metadata document zarr's `resize` would write: zarr's per-chunk `setitem`
and its hops through the event loop and a worker thread per file cost more than
the compression. The session's groups and arrays are made by zarr in memory and
written the same way (session/skeleton.py).

A failed chunk write (ENOSPC, say) shrinks the arrays back to the frames stored
before it and raises `ChunkWriteError`; the writer then accepts no more frames,
and `close()` still writes the final attributes.
"""

from __future__ import annotations

import getpass
import time
import uuid
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from saeda_collect import __version__
from saeda_collect.config import RigConfig
from saeda_collect.devices.base import Frame, SensorInfo
from saeda_collect.errors import ConfigError, DiskError
from saeda_collect.records.session import Clock, Gap, SensorRecord, SensorStats, SessionEvent, SessionRecord
from saeda_collect.session import layout
from saeda_collect.session.chunks import (
    COLUMN_COMPRESSORS,
    COUNTER_COMPRESSORS,
    ChunkEncoder,
    Rows,
    frame_compressors,
    frame_filters,
    write_files,
)
from saeda_collect.session.skeleton import create_hierarchy
from saeda_collect.tasks import label_text
from saeda_collect.validation import check_text, schema_version, validate
from saeda_collect.zarr_private import adopt_shape, shape_documents


@dataclass
class _Buffer:
    chunk_len: int
    frames: list[np.ndarray] = field(default_factory=list)
    stamps: list[int] = field(default_factory=list)
    counters: list[int] = field(default_factory=list)


class ChunkWriteError(DiskError):
    """A chunk could not be written; `errno` is the OS error's (ENOSPC when the disk is full)."""


# Every array is created with these, so a chunk on disk proves its frames were written.
ARRAY_CONFIG = {"write_empty_chunks": True}
GROW_CHUNKS = 64  # chunks the arrays are grown by at a time (about a minute of frames)
# At real time a chunk is flushed as soon as it is full (its frames span ~1 s). Frames
# arriving much faster (an unthrottled simulator, a writer catching up) are written up
# to MAX_BATCH_CHUNKS chunks per flush, which costs about what one chunk costs.
MAX_BATCH_CHUNKS = 16
BATCH_SPAN_NS = 500_000_000


def new_session_id(task: str, label: str | None, now: datetime) -> str:
    return f"{task}-{label_text(label)}-{now.strftime('%Y%m%dT%H%M%S')}-{uuid.uuid4().hex[:6]}"


class SessionWriter:
    """Create a session folder under `out_dir`, then `add()` frames, then `close()`.

    `label` None records a session without a label (its windows wait for an annotator).
    """

    def __init__(
        self,
        out_dir: str | Path,
        *,
        rig: RigConfig,
        sensors: dict[str, SensorInfo],
        task: str,
        label: str | None,
        operator: str | None = None,
        note: str = "",
        planned_duration_s: float | None = None,
    ) -> None:
        for name, text in (("label", label), ("operator", operator), ("note", note)):
            if text:  # before anything is written: a newline or an escape code would reach every listing
                check_text(text, name, "capture", error=ConfigError)
        now = datetime.now(UTC)
        self.session_id = new_session_id(task, label, now)
        self.path = Path(out_dir) / self.session_id
        rig_doc = rig.to_dict()
        self.record = SessionRecord(
            schema_version=schema_version("session"),
            saeda_version=__version__,
            session_id=self.session_id,
            status=layout.STATUS_RECORDING,
            task=task,
            label=label,
            operator=operator or getpass.getuser(),
            note=note,
            rig=rig_doc,
            clock=Clock(start_monotonic_ns=time.monotonic_ns(), start_unix_ns=time.time_ns(), start_iso=now.isoformat()),
            planned_duration_s=planned_duration_s,
            sensors={name: SensorRecord.from_info(info, rig_doc["sensors"].get(name, {}), name=name) for name, info in sensors.items()},
            stats={name: SensorStats() for name in sensors},
        )
        attributes = self.record.to_json()
        validate(attributes, "session", str(self.path))
        groups = {name: ({"info": info.to_dict()}, _array_specs(info)) for name, info in sensors.items()}
        self.root, self._arrays = create_hierarchy(self.path, attributes, groups)
        self._encoders = {name: {key: ChunkEncoder(a) for key, a in arrays.items()} for name, arrays in self._arrays.items()}
        self._shape_documents = {name: {key: shape_documents(a) for key, a in arrays.items()} for name, arrays in self._arrays.items()}
        self._buffers = {name: _Buffer(layout.chunk_length(info.fps)) for name, info in sensors.items()}
        self._stored = dict.fromkeys(sensors, 0)  # frames whose chunks are on disk, per sensor
        self.bytes_written = 0  # raw (uncompressed) bytes of frames, stamps and counters stored
        self.failed: OSError | None = None

    def add(self, sensor: str, frame: Frame) -> None:
        """Buffer one frame; a full second of frames is written as one chunk.

        Several chunks are written at once when frames arrive far faster than
        real time (see MAX_BATCH_CHUNKS); at most ~1 s of arrivals is buffered.

        Raises ChunkWriteError when that chunk cannot be written (and on every
        later call: a writer whose disk failed stores nothing more).
        """
        if self.failed is not None:
            raise ChunkWriteError(f"{self.path}: writing stopped after an earlier error: {self.failed}")
        buf = self._buffers[sensor]
        buf.frames.append(frame.data)
        buf.stamps.append(frame.stamp_ns)
        buf.counters.append(frame.counter)
        n = len(buf.frames)
        if n >= buf.chunk_len and (n >= MAX_BATCH_CHUNKS * buf.chunk_len or buf.stamps[-1] - buf.stamps[0] >= BATCH_SPAN_NS):
            self._flush(sensor, n - n % buf.chunk_len)

    def _flush(self, sensor: str, count: int | None = None) -> None:
        """Write the first `count` buffered frames (default all): whole chunks, bar the last at close."""
        buf = self._buffers[sensor]
        count = len(buf.frames) if count is None else count
        if not count:
            return
        arrays = self._arrays[sensor]
        start = self._stored[sensor]
        stop = start + count
        frames = buf.frames[:count]  # stacked by the encoder, in the order it stores them
        stamps = np.asarray(buf.stamps[:count], dtype=np.int64)
        counters = np.asarray(buf.counters[:count], dtype=np.int64)
        columns: dict[str, Rows] = {layout.FRAMES: frames, layout.STAMPS: stamps, layout.COUNTER: counters}
        grow_to = None
        if stop > arrays[layout.STAMPS].shape[0]:
            # GROW_CHUNKS flushes ahead: flushes of many chunks (far above real time) grow as rarely as single ones.
            grow_to = stop + (GROW_CHUNKS * -(-count // buf.chunk_len) - 1) * buf.chunk_len
        first = start // buf.chunk_len
        items = [item for key, enc in self._encoders[sensor].items() for item in enc.items(columns[key], first)]
        try:
            if grow_to is not None:  # the shape first: a chunk is only ever written inside it
                self._store_length(sensor, grow_to)
            write_files(self.path, items)
        except OSError as err:
            self._fail(sensor, start, err)
        finally:
            del buf.frames[:count], buf.stamps[:count], buf.counters[:count]
        self._stored[sensor] = stop
        self.record = self.record.with_stats(sensor, frames=stop)
        self.bytes_written += sum(frame.nbytes for frame in frames) + stamps.nbytes + counters.nbytes

    def _store_length(self, sensor: str, length: int) -> None:
        """Store `length` rows as the shape of every array of `sensor`, chunks untouched."""
        for key, array in self._arrays[sensor].items():
            shape = (length, *array.shape[1:])
            write_files(self.path / array.path, list(self._shape_documents[sensor][key](shape).items()))
            adopt_shape(array, shape)

    def _fail(self, sensor: str, stored: int, err: OSError) -> None:
        """Shrink the sensor's arrays back to the frames stored before `err`, then raise."""
        self.failed = err
        try:
            self._resize_with_zarr(sensor, stored)
        except OSError:
            pass  # metadata can't be written either: `saeda session repair` trims it later
        raise ChunkWriteError(f"{self.path}: could not write {sensor} frames from {stored}: {err}") from err

    def backdate(self, seconds: float) -> int:
        """Start the clock `seconds` ago and return the start, for a recording written
        faster than real time (synthesised, or replayed from elsewhere): stamps taken from
        it at the nominal rate then end before `close()` stamps the stop, as verify wants."""
        start_ns = time.monotonic_ns() - int(seconds * 1e9)
        self.record = replace(self.record, clock=replace(self.record.clock, start_monotonic_ns=start_ns))
        return start_ns

    def start_clock_at(self, start_ns: int, unix_ns: int) -> None:
        """Start the session's clock at `start_ns` (wall clock `unix_ns`), for a recording made
        elsewhere whose stamps are on its own clock (`saeda session import`); `close(stop_ns=...)`
        then ends it where the recording ends."""
        start_iso = datetime.fromtimestamp(unix_ns / 1e9, UTC).isoformat()
        self.record = replace(self.record, clock=Clock(start_monotonic_ns=start_ns, start_unix_ns=unix_ns, start_iso=start_iso))

    def set_imported(self, provenance: dict[str, Any]) -> None:
        """Keep where an imported session's frames came from (the session schema's `imported`)."""
        self.record = replace(self.record, imported=provenance)

    def frames_written(self, sensor: str) -> int:
        return self._stored[sensor]

    def _trim(self) -> None:
        """Shrink every array from its grown shape to the frames stored.

        After a failed write zarr's own resize does it, which also deletes any chunk
        that write left beyond the frames stored (`_fail`'s resize may have failed too)."""
        for sensor, arrays in self._arrays.items():
            stored = self._stored[sensor]
            if self.failed is not None:
                self._resize_with_zarr(sensor, stored)
            elif any(array.shape[0] != stored for array in arrays.values()):
                self._store_length(sensor, stored)

    def _resize_with_zarr(self, sensor: str, length: int) -> None:
        """zarr's own resize of the sensor's arrays to `length` rows: it deletes the chunks beyond."""
        for array in self._arrays[sensor].values():
            if array.shape[0] != length:
                array.resize((length, *array.shape[1:]))

    def update_stats(self, sensor: str, **counts: Any) -> None:
        """Set some of the sensor's counters (SensorStats fields)."""
        self.record = self.record.with_stats(sensor, **counts)

    def add_gap(self, sensor: str, gap: Gap) -> None:
        self.record = self.record.with_stats(sensor, gaps=(*self.record.sensor_stats(sensor).gaps, gap))

    def add_event(self, sensor: str, kind: str, t_s: float, detail: str = "", **extra: Any) -> None:
        """Record something that happened (gap, unplug, reconnect, disk_full, ...)."""
        self.record = self.record.with_event(SessionEvent(sensor=sensor, kind=kind, t_s=t_s, detail=detail, extra=extra))

    def checkpoint(self) -> None:
        """Store the attributes as they are now (status stays "recording").

        A killed session keeps the stats and events of its last checkpoint.
        """
        self._put_attrs()

    def close(self, status: str = layout.STATUS_COMPLETE, *, stop_ns: int | None = None) -> Path:
        """Write what is buffered and the final attributes; returns the session path.
        `stop_ns` ends the clock there instead of now, for a recording made at another pace
        (see `backdate` and `start_clock_at`).

        After a failed chunk write the buffered frames are discarded (the disk
        refused them) and only the attributes are written.
        """
        for sensor in self._buffers:
            if self.failed is not None:
                break
            try:
                self._flush(sensor)
            except ChunkWriteError:
                pass  # recorded in self.failed; the frames stored so far stay valid
        stop = time.monotonic_ns() if stop_ns is None else stop_ns
        self.record = replace(self.record, status=status, clock=replace(self.record.clock, stop_monotonic_ns=stop))
        try:
            self._trim()
            self._put_attrs()
        except OSError as err:
            raise DiskError(
                f"{self.path}: could not write the final attributes ({err}); free space, then run `saeda session repair {self.path}`"
            ) from err
        return self.path

    def _put_attrs(self) -> None:
        attributes = self.record.to_json()
        validate(attributes, "session", str(self.path))
        self.root.attrs.put(attributes)


def _array_specs(info: SensorInfo) -> dict[str, dict[str, Any]]:
    """`create_array` arguments of a sensor's arrays: empty, chunks of one second."""
    chunk_len = layout.chunk_length(info.fps)
    shape = tuple(info.shape)
    column = {"shape": (0,), "chunks": (chunk_len,), "dtype": "int64", "compressors": COLUMN_COMPRESSORS, "config": ARRAY_CONFIG}
    frames = {
        "shape": (0, *shape),
        "chunks": (chunk_len, *shape),
        "dtype": info.dtype,
        "config": ARRAY_CONFIG,
        "filters": frame_filters(info.dtype, 1 + len(shape)),
        "compressors": frame_compressors(info.dtype),
    }
    return {layout.FRAMES: frames, layout.STAMPS: column, layout.COUNTER: column | {"compressors": COUNTER_COMPRESSORS}}
