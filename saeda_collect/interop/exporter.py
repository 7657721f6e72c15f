"""`saeda session export SESSION --format mcap --out FILE.mcap`: a session Foxglove opens.

- Each sensor's frames as `foxglove.RawImage` on `/<sensor>` (uint8 mono8, uint16 16UC1,
  float32 32FC1; a 3-D frame as height = all axes but the last), the values as stored:
  the lidar's millimetres with its invalid codes, the radar's power.
- Each labelled window as a `foxglove.Event` on `/saeda/labels` (label_events.py).
- `/saeda/session` (JSON) at the session's start: who, what, the rig; `/saeda/capture_stats`
  (JSON) at its stop: the capture statistics. So the file spans the session's clock.
- Log time = publish time = header stamp = the wall clock (`start_unix_ns` + the stamp's
  offset from the session's start).

Beside it, `FILE.map.toml`: the import map that reads the file back into a session with
the same frames (byte for byte), the same stamps relative to the session's start, and the
same window labels. The file is written under a temporary name and renamed when complete.
"""

from __future__ import annotations

import heapq
import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from foxglove_schemas_protobuf.Event_pb2 import Event
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from mcap.writer import CompressionType, Writer
from mcap_protobuf.schema import register_schema

from saeda_collect import __version__
from saeda_collect.errors import SessionError
from saeda_collect.interop.importmap import ImportMap, LabelsMap, SensorMap, to_toml
from saeda_collect.interop.label_events import LABEL_KEY, timestamp, window_event
from saeda_collect.labels import load_session_labels
from saeda_collect.outputs import refuse_existing, written_whole
from saeda_collect.progress import SILENT, Progress
from saeda_collect.session.reader import Session
from saeda_collect.session.verify import verify
from saeda_collect.windows import compute_windows

ENCODINGS = {"uint8": "mono8", "uint16": "16UC1", "float32": "32FC1"}  # what Foxglove shows, one channel
LABELS_TOPIC, SESSION_TOPIC, STATS_TOPIC = "/saeda/labels", "/saeda/session", "/saeda/capture_stats"
READ_CHUNKS = 32  # about 32 s of one sensor's frames (10 MB of HPS-3D lidar)
COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}


@dataclass(frozen=True)
class ExportReport:
    mcap: Path
    map: Path
    frames: dict[str, int]
    label_events: int


def map_path(out: Path) -> Path:
    """Where the map of an export to `out` goes: FILE.mcap -> FILE.map.toml."""
    return out.with_name(f"{out.stem}.map.toml")


def export_session(session_path: str | Path, out: str | Path, *, compression: str = "zstd", progress: Progress = SILENT) -> ExportReport:
    """Write the session at `session_path` as the MCAP file `out` and its map beside it."""
    out = Path(out)
    session = Session(session_path)
    problems = verify(session.path, decode=False)
    if problems:
        raise SessionError(f"{session.path}: not exported, `saeda session verify` finds: {problems[0]}")
    encodings = {s: _encoding(session, s) for s in session.sensors}
    for path in (out, map_path(out)):
        refuse_existing(path)
    with written_whole(out) as tmp, open(tmp, "wb") as stream:
        writer = Writer(stream, compression=COMPRESSION[compression])
        writer.start(profile="", library=f"saeda {__version__}")
        frames = _write_frames(writer, session, encodings, progress)
        events = _write_labels(writer, session)
        _write_session_records(writer, session)
        writer.finish()
    with written_whole(map_path(out)) as tmp:
        tmp.write_text(to_toml(export_map(session, encodings)))
    return ExportReport(out, map_path(out), frames, events)


def _encoding(session: Session, sensor: str) -> str:
    dtype = session.info(sensor).dtype
    if dtype not in ENCODINGS:
        raise SessionError(f"{session.path}: sensor {sensor} holds {dtype} frames; RawImage export takes {', '.join(ENCODINGS)}")
    return ENCODINGS[dtype]


def wall_ns(session: Session, stamp_ns: int) -> int:
    """A session stamp on the wall clock: the session's start_unix_ns plus its offset from the start."""
    clock = session.record.clock
    return clock.start_unix_ns + (stamp_ns - clock.start_monotonic_ns)


def _write_frames(writer: Writer, session: Session, encodings: dict[str, str], progress: Progress) -> dict[str, int]:
    schema = register_schema(writer, RawImage)
    channels = {s: writer.register_channel(topic=f"/{s}", message_encoding="protobuf", schema_id=schema) for s in session.sensors}
    advance = progress.task("exporting frames", total=sum(session.n_frames(s) for s in session.sensors))
    for sensor, stamp, counter, frame in heapq.merge(*(_frames(session, s) for s in session.sensors), key=lambda row: row[1]):
        when = wall_ns(session, stamp)
        height, width = (int(np.prod(frame.shape[:-1])), frame.shape[-1]) if frame.ndim > 1 else (1, frame.shape[0])
        image = RawImage(
            timestamp=timestamp(when),
            frame_id=sensor,
            width=width,
            height=height,
            encoding=encodings[sensor],
            step=width * frame.itemsize,
            data=frame.tobytes(),
        )
        writer.add_message(
            channels[sensor], log_time=when, data=image.SerializeToString(), publish_time=when, sequence=counter & 0xFFFFFFFF
        )
        advance(1)
    return {s: session.n_frames(s) for s in session.sensors}


def _frames(session: Session, sensor: str) -> Iterator[tuple[str, int, int, np.ndarray]]:
    """(sensor, stamp, counter, frame) in order, READ_CHUNKS chunks a read (each read through
    zarr is a round trip to its event loop; a few MB at once bound the memory)."""
    frames = session.frames(sensor)
    stamps, counters = session.stamps_ns(sensor), session.array(sensor, "counter")[:]
    step = frames.chunks[0] * READ_CHUNKS
    for lo in range(0, frames.shape[0], step):
        block = np.ascontiguousarray(frames[lo : lo + step], dtype=frames.dtype.newbyteorder("<"))
        for k, frame in enumerate(block):
            yield sensor, int(stamps[lo + k]), int(counters[lo + k]), frame


def _write_labels(writer: Writer, session: Session) -> int:
    """One foxglove.Event per labelled window, at the window's start."""
    state = load_session_labels(session)
    windows = compute_windows(session, state.window_params)
    channel = writer.register_channel(topic=LABELS_TOPIC, message_encoding="protobuf", schema_id=register_schema(writer, Event))
    start = session.record.clock.start_unix_ns
    count = 0
    for window in windows:
        label = state.label(window.id)
        if label is None:
            continue
        lo, hi = start + round(window.start_s * 1e9), start + round(window.end_s * 1e9)
        writer.add_message(channel, log_time=lo, publish_time=lo, data=window_event(lo, hi, label, window.id).SerializeToString())
        count += 1
    return count


def _write_session_records(writer: Writer, session: Session) -> None:
    """The session's identity at its start and its capture statistics at its stop (JSON)."""
    record = session.record
    stop = wall_ns(session, record.clock.stop_monotonic_ns or record.clock.start_monotonic_ns)
    for topic, when, doc in (
        (SESSION_TOPIC, record.clock.start_unix_ns, record.identity_json()),
        (STATS_TOPIC, stop, record.capture_json()),
    ):
        channel = writer.register_channel(topic=topic, message_encoding="json", schema_id=0)
        writer.add_message(channel, log_time=when, publish_time=when, data=json.dumps(doc).encode())


def export_map(session: Session, encodings: dict[str, str]) -> ImportMap:
    """The map that imports the export back: every value kept as stored, the labels from the events."""
    sensors = {}
    for name in session.sensors:
        info = session.info(name)
        shape = info.shape if len(info.shape) != 2 else None
        sensors[name] = SensorMap(
            name=name, topic=f"/{name}", fps=info.fps, shape=shape, modality=info.modality, units=info.units, invalid_min=info.invalid_min
        )
    state = load_session_labels(session)
    return ImportMap(
        task=session.task,
        label=session.label,
        clock="log_time",
        sensors=sensors,
        labels=LabelsMap(LABELS_TOPIC, LABEL_KEY, state.window_params),
    )
