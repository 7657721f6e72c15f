"""A session's attributes as typed records: parsed once, written back as they were read.

The root group of a session folder holds one JSON document (schemas/session.schema.json).
`SessionRecord.from_json` checks it against the schema, refuses a newer major version and
migrates older ones; `to_json` writes the same document back. Keys a newer minor version
added and this one does not know are kept as they were (`extra`), so a record read and
written again loses nothing.

A sensor's frame semantics (modality, units, invalid codes) are recorded since schema 1.1.
For sessions written before, and for sensors whose driver declared none, they are derived
from the rig config the session stores: driver "hps3d" (or modality "lidar") is lidar
depth in mm with the HPS-3D's invalid codes; driver "walabot" (or modality "radar") is
radar power with none; any other sensor is its rig modality, or else its name, in unknown
units with no invalid codes. `SensorRecord.declared` says which, so that a derived
semantics is never written into a document that did not hold it.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any

from saeda_collect.devices.base import SensorInfo
from saeda_collect.devices.hps3d.protocol import INVALID_MIN as HPS3D_INVALID_MIN
from saeda_collect.errors import SaedaError
from saeda_collect.validation import check_schema_version, validate

SCHEMA_ID = "saeda.session"
STATUS_RECORDING, STATUS_COMPLETE, STATUS_REPAIRED = "recording", "complete", "repaired"
UNKNOWN_UNITS = "unknown"
_DRIVER_MODALITY = {"hps3d": "lidar", "walabot": "radar"}
# modality -> (units, invalid_min) of the devices this toolkit drives, for sessions that did not record them
_DERIVED = {"lidar": ("mm", HPS3D_INVALID_MIN), "radar": ("power", None)}
_EMPTY: Mapping[str, Any] = MappingProxyType({})


@dataclass(frozen=True, kw_only=True)
class SensorRecord:
    """One sensor of a session: what its driver reported, and how to read its frames
    (values >= `invalid_min` are invalid codes; None: none are)."""

    model: str
    serial: str
    firmware: str
    shape: tuple[int, ...]
    dtype: str
    fps: float
    stamp_point: str  # which instant the host stamp marks, e.g. "header" or "after_trigger"
    modality: str
    units: str
    invalid_min: int | None
    declared: bool  # the semantics were recorded, not derived from the rig (module docstring)

    @classmethod
    def from_info(cls, info: SensorInfo, rig_sensor: Mapping[str, Any], *, name: str) -> SensorRecord:
        """What the driver of sensor `name` reports, as the session stores it."""
        return cls.from_json(info.to_dict(), rig_sensor, name=name)

    @classmethod
    def from_json(cls, doc: Mapping[str, Any], rig_sensor: Mapping[str, Any], *, name: str) -> SensorRecord:
        """A sensor's entry (validated by the session schema) and its rig config, for derivation."""
        declared = "modality" in doc
        if declared:
            modality, units, invalid_min = doc["modality"], doc["units"], doc["invalid_min"]
        else:
            modality = _DRIVER_MODALITY.get(rig_sensor.get("driver", ""), rig_sensor.get("modality", name))
            units, invalid_min = _DERIVED.get(modality, (UNKNOWN_UNITS, None))
        return cls(
            model=doc["model"],
            serial=doc["serial"],
            firmware=doc["firmware"],
            shape=tuple(doc["shape"]),
            dtype=doc["dtype"],
            fps=float(doc["fps"]),
            stamp_point=doc["stamp_point"],
            modality=modality,
            units=units,
            invalid_min=invalid_min,
            declared=declared,
        )

    def to_json(self) -> dict[str, Any]:
        doc: dict[str, Any] = {
            "model": self.model,
            "serial": self.serial,
            "firmware": self.firmware,
            "shape": list(self.shape),
            "dtype": self.dtype,
            "fps": self.fps,
            "stamp_point": self.stamp_point,
        }
        if self.declared:
            doc |= {"modality": self.modality, "units": self.units, "invalid_min": self.invalid_min}
        return doc


@dataclass(frozen=True, kw_only=True)
class Gap:
    """Seconds from the session's start during which a sensor delivered nothing (an unplug)."""

    start_s: float
    end_s: float
    reason: str

    @classmethod
    def from_json(cls, doc: Mapping[str, Any]) -> Gap:
        return cls(start_s=float(doc["start_s"]), end_s=float(doc["end_s"]), reason=doc["reason"])

    def to_json(self) -> dict[str, Any]:
        return {"start_s": self.start_s, "end_s": self.end_s, "reason": self.reason}


@dataclass(frozen=True, kw_only=True)
class SensorStats:
    """A sensor's capture counters. `discarded_bytes` is None in sessions before schema 1.2,
    `warnings` None before 1.3 (and in captures: only an import has any)."""

    frames: int = 0
    device_drops: int = 0
    queue_drops: int = 0
    crc_errors: int = 0
    discarded_bytes: int | None = 0
    gaps: tuple[Gap, ...] = ()
    warnings: tuple[str, ...] | None = None

    @classmethod
    def from_json(cls, doc: Mapping[str, Any]) -> SensorStats:
        warnings = doc.get("warnings")
        return cls(
            frames=doc["frames"],
            device_drops=doc["device_drops"],
            queue_drops=doc["queue_drops"],
            crc_errors=doc["crc_errors"],
            discarded_bytes=doc.get("discarded_bytes"),
            gaps=tuple(Gap.from_json(g) for g in doc["gaps"]),
            warnings=None if warnings is None else tuple(warnings),
        )

    def to_json(self) -> dict[str, Any]:
        doc: dict[str, Any] = {
            "frames": self.frames,
            "device_drops": self.device_drops,
            "queue_drops": self.queue_drops,
            "crc_errors": self.crc_errors,
        }
        if self.discarded_bytes is not None:
            doc["discarded_bytes"] = self.discarded_bytes
        doc["gaps"] = [g.to_json() for g in self.gaps]
        if self.warnings is not None:
            doc["warnings"] = list(self.warnings)
        return doc


@dataclass(frozen=True, kw_only=True)
class SessionEvent:
    """Something that happened during a capture (gap, unplug, reconnect, disk_full, stop, ...);
    `extra` holds the fields a kind adds (an unplug's error, a reconnect's attempts)."""

    sensor: str
    kind: str
    t_s: float
    detail: str = ""
    extra: Mapping[str, Any] = field(default_factory=dict)

    @classmethod
    def from_json(cls, doc: Mapping[str, Any]) -> SessionEvent:
        known = {"sensor", "kind", "t_s", "detail"}
        return cls(
            sensor=doc["sensor"],
            kind=doc["kind"],
            t_s=float(doc["t_s"]),
            detail=doc["detail"],
            extra={k: v for k, v in doc.items() if k not in known},
        )

    def to_json(self) -> dict[str, Any]:
        return {"sensor": self.sensor, "kind": self.kind, "t_s": self.t_s, "detail": self.detail, **self.extra}


@dataclass(frozen=True, kw_only=True)
class Clock:
    """The host clock of a session: its monotonic start (the zero of every `*_s`), the wall
    clock at that instant, and the monotonic stop (None while recording)."""

    start_monotonic_ns: int
    start_unix_ns: int
    start_iso: str
    stop_monotonic_ns: int | None = None

    @classmethod
    def from_json(cls, doc: Mapping[str, Any]) -> Clock:
        return cls(
            start_monotonic_ns=doc["start_monotonic_ns"],
            start_unix_ns=doc["start_unix_ns"],
            start_iso=doc["start_iso"],
            stop_monotonic_ns=doc.get("stop_monotonic_ns"),
        )

    @property
    def duration_s(self) -> float | None:
        return None if self.stop_monotonic_ns is None else (self.stop_monotonic_ns - self.start_monotonic_ns) / 1e9

    def to_json(self) -> dict[str, Any]:
        doc: dict[str, Any] = {
            "start_monotonic_ns": self.start_monotonic_ns,
            "start_unix_ns": self.start_unix_ns,
            "start_iso": self.start_iso,
        }
        if self.stop_monotonic_ns is not None:
            doc["stop_monotonic_ns"] = self.stop_monotonic_ns
        return doc


_KNOWN_KEYS = frozenset(
    {
        "schema",
        "schema_version",
        "saeda_version",
        "session_id",
        "status",
        "task",
        "label",
        "operator",
        "note",
        "rig",
        "clock",
        "planned_duration_s",
        "sensors",
        "stats",
        "events",
        "imported",
    }
)


@dataclass(frozen=True, kw_only=True)
class SessionRecord:
    """A session's attributes. `rig` is the rig config as captured (RigConfig.to_dict), kept
    as stored: a session from another lab's rig may name drivers this one does not know.
    `imported` is where `saeda session import` took it from (None when captured here)."""

    schema_version: str
    saeda_version: str
    session_id: str
    status: str
    task: str
    label: str | None
    operator: str
    note: str
    rig: Mapping[str, Any]
    clock: Clock
    planned_duration_s: float | None
    sensors: Mapping[str, SensorRecord]
    stats: Mapping[str, SensorStats]
    events: tuple[SessionEvent, ...] = ()
    imported: Mapping[str, Any] | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)

    @classmethod
    def from_json(cls, doc: Any, source: str, error: type[SaedaError]) -> SessionRecord:
        """The session document at `source`, checked: schema id, major version, the schema."""
        if not isinstance(doc, Mapping) or doc.get("schema") != SCHEMA_ID:
            found = doc.get("schema") if isinstance(doc, Mapping) else type(doc).__name__
            raise error(f"{source}: attribute schema is {found!r}, expected {SCHEMA_ID!r}")
        check_schema_version("session", doc.get("schema_version", "0"), source)
        validate(doc, "session", source)
        rig_sensors = doc["rig"].get("sensors", {})
        sensors = {
            name: SensorRecord.from_json(info, _mapping_or_empty(rig_sensors.get(name)), name=name) for name, info in doc["sensors"].items()
        }
        return cls(
            schema_version=doc["schema_version"],
            saeda_version=doc["saeda_version"],
            session_id=doc["session_id"],
            status=doc["status"],
            task=doc["task"],
            label=doc["label"],
            operator=doc["operator"],
            note=doc["note"],
            rig=doc["rig"],
            clock=Clock.from_json(doc["clock"]),
            planned_duration_s=doc.get("planned_duration_s"),
            sensors=sensors,
            stats={name: SensorStats.from_json(s) for name, s in doc["stats"].items()},
            events=tuple(SessionEvent.from_json(e) for e in doc["events"]),
            imported=doc.get("imported"),
            extra={k: v for k, v in doc.items() if k not in _KNOWN_KEYS},
        )

    def to_json(self) -> dict[str, Any]:
        doc = {
            "schema": SCHEMA_ID,
            "schema_version": self.schema_version,
            "saeda_version": self.saeda_version,
            "session_id": self.session_id,
            "status": self.status,
            "task": self.task,
            "label": self.label,
            "operator": self.operator,
            "note": self.note,
            "rig": copy.deepcopy(dict(self.rig)),
            "clock": self.clock.to_json(),
            "planned_duration_s": self.planned_duration_s,
            "sensors": {n: s.to_json() for n, s in self.sensors.items()},
            "stats": {n: s.to_json() for n, s in self.stats.items()},
            "events": [e.to_json() for e in self.events],
            **self.extra,
        }
        if self.imported is not None:
            doc["imported"] = copy.deepcopy(dict(self.imported))
        return doc

    def identity_json(self) -> dict[str, Any]:
        """What the session is (an export's session record): every field but its capture's outcome."""
        doc = self.to_json()
        return {key: doc[key] for key in ("session_id", "task", "label", "operator", "note", "rig", "clock", "sensors")}

    def capture_json(self) -> dict[str, Any]:
        """How its capture went (an export's stats record)."""
        return {"stats": {n: s.to_json() for n, s in self.stats.items()}, "events": [e.to_json() for e in self.events]}

    @property
    def rig_name(self) -> str:
        return str(self.rig["name"])

    def sensor(self, name: str, error: type[SaedaError]) -> SensorRecord:
        """One sensor; `error` names the sensors there are."""
        if name not in self.sensors:
            raise error(f"session {self.session_id}: no sensor {name!r}; sensors: {', '.join(sorted(self.sensors)) or 'none'}")
        return self.sensors[name]

    def sensor_stats(self, name: str) -> SensorStats:
        """The sensor's counters; zeros for a sensor the stats do not name (an older import)."""
        return self.stats.get(name, SensorStats())

    def with_stats(self, name: str, **changes: Any) -> SessionRecord:
        return replace(self, stats={**self.stats, name: replace(self.sensor_stats(name), **changes)})

    def with_event(self, event: SessionEvent) -> SessionRecord:
        return replace(self, events=(*self.events, event))


def _mapping_or_empty(value: Any) -> Mapping[str, Any]:
    return value if isinstance(value, Mapping) else _EMPTY
