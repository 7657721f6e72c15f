"""The import map: which topic of a recording is which sensor, and how to read it.

A TOML file validated against `schemas/import_map.schema.json` (design.md's "Import
map"), parsed into frozen dataclasses; an error names the file and the field.
`to_toml` writes one back (export writes the map that re-imports its file).
"""

from __future__ import annotations

import json
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from saeda_collect.errors import ConfigError, SaedaError, SchemaError
from saeda_collect.tasks import get_task
from saeda_collect.validation import validate
from saeda_collect.windows import WindowParams

CLOCKS = ("header", "log_time")
MAX_MAP_BYTES = 1 << 20  # a map is a few lines; anything larger is not one


@dataclass(frozen=True)
class SensorMap:
    """One sensor: the topic whose messages are its frames, and what they mean."""

    name: str
    topic: str
    fps: float
    field: str | None = None  # the PointCloud2 / custom array field; None for images
    shape: tuple[int, ...] | None = None  # the frame's shape where a message holds a flat array
    modality: str | None = None  # None: the sensor's name
    units: str | None = None
    invalid_min: int | None = None  # given: values are kept as they are, those >= it invalid
    dtype: str | None = None  # of a JSON number array

    @property
    def modality_name(self) -> str:
        return self.modality or self.name


@dataclass(frozen=True)
class LabelsMap:
    """Window labels kept in the recording as foxglove.Event messages on `topic`."""

    topic: str
    key: str
    window_params: WindowParams


@dataclass(frozen=True)
class ImportMap:
    task: str
    label: str | None  # None: unlabelled
    clock: str  # "header" | "log_time"
    sensors: dict[str, SensorMap]
    labels: LabelsMap | None = None
    source: str = "<map>"

    def to_dict(self) -> dict[str, Any]:
        """The map as its TOML holds it (valid against the schema)."""
        doc: dict[str, Any] = {"task": self.task, "clock": self.clock}
        doc.update({"label": self.label} if self.label is not None else {"unlabelled": True})
        doc["sensors"] = {name: _sensor_dict(s) for name, s in self.sensors.items()}
        if self.labels is not None:
            doc["labels"] = {"topic": self.labels.topic, "key": self.labels.key, **self.labels.window_params.to_dict()}
        return doc


def _sensor_dict(s: SensorMap) -> dict[str, Any]:
    d = {
        "topic": s.topic,
        "field": s.field,
        "fps": s.fps,
        "shape": list(s.shape) if s.shape else None,
        "modality": s.modality,
        "units": s.units,
        "invalid_min": s.invalid_min,
        "dtype": s.dtype,
    }
    return {k: v for k, v in d.items() if v is not None}


def map_from_dict(data: dict[str, Any], source: str) -> ImportMap:
    """Validate `data` (a parsed map) and build the ImportMap; ConfigError names `source` and the field."""
    if isinstance(data, dict) and ("label" in data) == ("unlabelled" in data):
        raise ConfigError(f'{source}: give the session\'s label (label = "tiles") or unlabelled = true, one of the two')
    try:
        validate(data, "import_map", source)
        label = data.get("label")
        if label is not None:
            get_task(data["task"]).check_label(label)
        else:
            get_task(data["task"])
        labels = data.get("labels")
        window_params = None if labels is None else WindowParams(labels["length_s"], labels["stride_s"], labels["min_coverage"])
    except SchemaError as err:
        raise ConfigError(str(err)) from err
    except SaedaError as err:
        raise ConfigError(f"{source}: {err}") from err
    topics = [s["topic"] for s in data["sensors"].values()]
    if len(set(topics)) != len(topics):
        raise ConfigError(f"{source}: two sensors read one topic; give each sensor its own topic")
    sensors = {
        name: SensorMap(name=name, **{**spec, "shape": tuple(spec["shape"]) if "shape" in spec else None})
        for name, spec in data["sensors"].items()
    }
    return ImportMap(
        task=data["task"],
        label=label,
        clock=data["clock"],
        sensors=sensors,
        source=source,
        labels=None if labels is None else LabelsMap(labels["topic"], labels["key"], window_params),
    )


def load_map(path: str | Path) -> ImportMap:
    """Read and validate an import map TOML file."""
    path = Path(path)
    try:
        if path.stat().st_size > MAX_MAP_BYTES:
            raise ConfigError(f"{path}: {path.stat().st_size} bytes is no import map (at most {MAX_MAP_BYTES})")
        data = tomllib.loads(path.read_text())
    except FileNotFoundError as err:
        raise ConfigError(f"{path}: import map not found") from err
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ConfigError(f"{path}: not valid TOML: {err}") from err
    return map_from_dict(data, str(path))


def to_toml(import_map: ImportMap) -> str:
    """The map as TOML text (strings and lists written as JSON, which TOML reads the same)."""
    doc = import_map.to_dict()
    lines = [f"{key} = {_value(doc[key])}" for key in ("task", "label", "unlabelled", "clock") if key in doc]
    for name, spec in doc["sensors"].items():
        lines += ["", f"[sensors.{name}]", *(f"{k} = {_value(v)}" for k, v in spec.items())]
    if "labels" in doc:
        lines += ["", "[labels]", *(f"{k} = {_value(v)}" for k, v in doc["labels"].items())]
    return "\n".join(lines) + "\n"


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return json.dumps(value)  # JSON strings, numbers and flat lists are valid TOML values
