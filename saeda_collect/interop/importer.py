"""`saeda session import`: a recording from another rig -> one new session folder.

The frames go through the session writer, so the result verifies, repairs, windows and
enters a dataset like a captured session. The session is built in a hidden folder under
`out_dir` and moved into place when complete: a refusal leaves nothing behind.

Stamps are the map's clock (the message's header stamp, or the recorder's log time),
and the session's clock runs on it: from the first stored frame (with `log_time`, from
the recording's first message) to the last. What was checked and skipped is kept in each
sensor's stats (`warnings`), where the recording came from in `imported`.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from saeda_collect.config import RigConfig, SensorConfig
from saeda_collect.devices.base import Frame, SensorInfo
from saeda_collect.errors import SaedaError
from saeda_collect.interop import messages
from saeda_collect.interop.checks import Layout, SensorChecks
from saeda_collect.interop.importmap import ImportMap, SensorMap
from saeda_collect.interop.label_events import LabelEvent, apply_label_events, label_event
from saeda_collect.interop.sources import Entry, Recording, RecordingError, one_line, open_recording
from saeda_collect.outputs import check_writable
from saeda_collect.progress import SILENT, Progress
from saeda_collect.session.writer import SessionWriter

DRIVER = "imported"  # the rig driver of an imported sensor


@dataclass(frozen=True)
class ImportReport:
    session: Path
    frames: dict[str, int]
    warnings: list[str]
    stopped: str | None  # where damage stopped the reading (with partial=True); None: read to the end


def import_recording(
    recording_path: str | Path,
    import_map: ImportMap,
    out_dir: str | Path,
    *,
    partial: bool = False,
    operator: str | None = None,
    progress: Progress = SILENT,
) -> ImportReport:
    """Import the recording at `recording_path` as `import_map` says, into a new session
    folder under `out_dir`. Damage (a cut file, a message that does not decode) is a
    RecordingError naming where, unless `partial`: then what can be read is imported and
    the damage reported."""
    with open_recording(recording_path) as recording:
        return _import(recording, import_map, Path(out_dir), partial, operator, progress)


def _import(
    recording: Recording, import_map: ImportMap, out_dir: Path, partial: bool, operator: str | None, progress: Progress
) -> ImportReport:
    _check_topics(recording, import_map)
    firsts = _first_frames(recording, import_map, partial)
    out_dir.mkdir(parents=True, exist_ok=True)
    check_writable(out_dir)
    staging = out_dir / f".saeda-import-{os.getpid()}.partial"
    try:
        staging.mkdir()
        run = _Run(recording, import_map, firsts, partial)
        writer = SessionWriter(
            staging,
            rig=_rig(recording, import_map),
            sensors=run.infos(),
            task=import_map.task,
            label=import_map.label,
            operator=operator,
            note=f"imported from {recording.path.name}",
        )
        run.write(writer, progress)
        path = run.finish(writer)
        final = out_dir / path.name
        os.replace(path, final)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return ImportReport(final, {s: c.stored for s, c in run.checks.items()}, run.all_warnings, recording.damage)


def _check_topics(recording: Recording, import_map: ImportMap) -> None:
    """A mapped topic the recording does not list is refused before anything is read."""
    if recording.topics is None:
        return
    for topic in _mapped_topics(import_map):
        if topic not in recording.topics:
            listed = ", ".join(repr(t) for t in sorted(recording.topics)[:12]) or "none"
            raise RecordingError(f"{recording.path}: no topic {topic!r} (the map's); the recording has {listed}")


def _mapped_topics(import_map: ImportMap) -> list[str]:
    return [s.topic for s in import_map.sensors.values()] + ([import_map.labels.topic] if import_map.labels else [])


@dataclass(frozen=True)
class _First:
    kind: str
    decoded: messages.Decoded


def _first_frames(recording: Recording, import_map: ImportMap, partial: bool) -> dict[str, _First]:
    """Each sensor's first frame (its shape, dtype and meaning make the session's arrays)."""
    by_topic = {s.topic: s for s in import_map.sensors.values()}
    firsts: dict[str, _First] = {}
    seen = dict.fromkeys(by_topic, 0)
    for entry in recording.entries(set(by_topic)):
        sensor = by_topic[entry.topic]
        seen[entry.topic] += 1
        if sensor.name in firsts:
            continue
        kind = messages.message_kind(entry.type_name)
        decoded = _decoded(entry, kind, sensor, seen[entry.topic] - 1, recording, partial)
        if decoded is not None:
            firsts[sensor.name] = _First(kind, decoded)
        if len(firsts) == len(by_topic):
            break
    for sensor in import_map.sensors.values():
        if sensor.name not in firsts:
            stopped = f"; the reading stopped {recording.damage}" if recording.damage else ""
            raise RecordingError(f"{recording.path}: topic {sensor.topic!r} (sensor {sensor.name}) is missing or holds no frame{stopped}")
    recording.damage = None  # the full read below finds it again
    return firsts


def _decoded(entry: Entry, kind: str, sensor: SensorMap, index: int, recording: Recording, partial: bool) -> messages.Decoded | None:
    """The frame of `entry`; None where it is damaged and `partial` allows skipping it."""
    try:
        return messages.decode(entry.decode(), kind, sensor)
    except SaedaError:
        raise
    except Exception as err:  # untrusted bytes: any decoder failure is a damaged message
        reason = one_line(err)
        if partial:
            return None
        raise RecordingError(
            f"{recording.path}: topic {entry.topic!r} message {index} at log time {entry.log_time_ns} ns "
            f"holds no frame ({reason}); nothing was imported (--partial imports around it)"
        ) from err


class _Run:
    """One import: reads every entry, checks it, writes the frames that pass."""

    def __init__(self, recording: Recording, import_map: ImportMap, firsts: dict[str, _First], partial: bool) -> None:
        self.recording, self.map, self.firsts, self.partial = recording, import_map, firsts, partial
        self.by_topic = {s.topic: s for s in import_map.sensors.values()}
        self.checks = {s.name: SensorChecks(s.name, s.topic, s.fps, Layout.of(firsts[s.name].decoded)) for s in import_map.sensors.values()}
        self.events: list[LabelEvent] = []
        self.all_warnings: list[str] = []

    def infos(self) -> dict[str, SensorInfo]:
        infos = {}
        for name, sensor in self.map.sensors.items():
            layout = self.checks[name].layout
            infos[name] = SensorInfo(
                model=self.firsts[name].kind,
                serial="",
                firmware="",
                shape=layout.shape,
                dtype=layout.dtype,
                fps=sensor.fps,
                stamp_point=self.map.clock,
                modality=sensor.modality_name,
                units=layout.units,
                invalid_min=layout.invalid_min,
            )
        return infos

    def write(self, writer: SessionWriter, progress: Progress) -> None:
        advance = progress.task("importing", total=None)
        labels_topic = self.map.labels.topic if self.map.labels else None
        for entry in self.recording.entries(set(self.by_topic) | ({labels_topic} if labels_topic else set())):
            if entry.topic == labels_topic:
                self._label(entry)
                continue
            sensor = self.by_topic[entry.topic]
            checks = self.checks[sensor.name]
            index = checks.messages
            checks.messages += 1
            decoded = _decoded(entry, self.firsts[sensor.name].kind, sensor, index, self.recording, self.partial)
            if decoded is None:
                checks.skip("damaged", f"message {index} at log time {entry.log_time_ns} ns")
                continue
            if checks.admit(index, decoded, self._stamp(entry, decoded, sensor)):
                writer.add(sensor.name, Frame(decoded.frame, checks.last_stamp, index))
                advance(1)
        if self.recording.damage and not self.partial:
            raise RecordingError(
                f"{self.recording.path}: damaged {self.recording.damage}; nothing was imported (--partial imports what comes before it)"
            )

    def _stamp(self, entry: Entry, decoded: messages.Decoded, sensor: SensorMap) -> int:
        if self.map.clock == "log_time":
            return entry.log_time_ns
        if decoded.stamp_ns is None:
            raise RecordingError(
                f'{self.recording.path}: topic {sensor.topic!r} ({entry.type_name!r}) has no header stamp; use clock = "log_time"'
            )
        return decoded.stamp_ns

    def _label(self, entry: Entry) -> None:
        try:
            self.events.append(label_event(entry.decode(), self.map.labels.key))
        except SaedaError:
            raise
        except Exception as err:  # untrusted bytes, as for frames
            self.all_warnings.append(
                f"labels ({entry.topic!r}): an event at log time {entry.log_time_ns} ns was skipped ({type(err).__name__})"
            )

    def finish(self, writer: SessionWriter) -> Path:
        """Check that every sensor stored frames, set the clock, stats and provenance, close, label."""
        sensor_warnings = []
        for name, checks in self.checks.items():
            if not checks.stored:
                raise RecordingError(f"{self.recording.path}: topic {checks.topic!r} (sensor {name}) gave no frame a session can hold")
            writer.update_stats(name, warnings=tuple(checks.warnings()))
            sensor_warnings += checks.warnings()
        self.all_warnings[:0] = sensor_warnings
        start, stop = self._span()
        writer.start_clock_at(start, start)
        writer.set_imported(
            {
                "recording": self.recording.path.name,
                "format": self.recording.format,
                "library": self.recording.library,
                "clock": self.map.clock,
                "map": self.map.to_dict(),
                "stopped": self.recording.damage,
            }
        )
        if self.recording.damage:
            writer.add_event("", "recording_cut", (stop - start) / 1e9, f"reading stopped {self.recording.damage}")
        path = writer.close(stop_ns=stop)
        if self.map.labels is not None and not self.events:
            self.all_warnings.append(
                f"labels ({self.map.labels.topic!r}): the recording holds no label event there; the session keeps its map label"
            )
        elif self.map.labels is not None:
            self.all_warnings += apply_label_events(path, self.events, self.map.labels, start, self.recording.path.name)
        return path

    def _span(self) -> tuple[int, int]:
        """The session's clock: its frames' first to last stamp, widened to the recording's
        first and last message where the stamps are the recorder's log times."""
        firsts = [c.first_stamp for c in self.checks.values()]
        lasts = [c.last_stamp for c in self.checks.values()]
        if self.map.clock == "log_time" and self.recording.first_log_ns is not None:
            firsts.append(self.recording.first_log_ns)
            lasts.append(self.recording.last_log_ns)
        return min(firsts), max(lasts)


def _rig(recording: Recording, import_map: ImportMap) -> RigConfig:
    """The rig as the map describes it: one `imported` sensor per topic."""
    sensors = {
        name: SensorConfig(
            name, DRIVER, s.fps, {k: v for k, v in (("topic", s.topic), ("field", s.field), ("modality", s.modality_name)) if v}
        )
        for name, s in import_map.sensors.items()
    }
    return RigConfig(name=f"imported: {recording.path.name}", sensors=sensors)
