"""A dataset's documents as typed records: its root, a session's entry in it, a session group,
and the windows a session group holds.

Both documents follow schemas/dataset.schema.json: the root group (`DatasetRecord`: task,
windowing, split parameters, the sessions' entries, the split summary, the train
statistics, the release) and one group per session (`SessionGroup`: the session's own
attributes, its hashes, its windows, its labels and the split of each window). Each is
parsed once, after the schema check that `from_json` runs, and `to_json` writes the same
document back. A session group's windows and splits run side by side: lists of another
length are refused, so a crafted pack cannot drop windows silently.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from numbers import Real
from typing import Any

from saeda_collect.errors import ConfigError, DatasetError
from saeda_collect.records.fields import ErrorType, mapping, same_length
from saeda_collect.records.session import SessionRecord
from saeda_collect.validation import check_schema_version, schema_version, validate

SCHEMA_ID = "saeda.dataset"
SESSION_SCHEMA_ID = "saeda.dataset.session"
SCHEMA_NAME = "dataset"

DEFAULT_LENGTH_S = 5.0
DEFAULT_STRIDE_S = 3.0  # 40% overlap, as in the paper
DEFAULT_MIN_COVERAGE = 0.9
# Allowed ranges, so that no option or file asks for unbounded work: the stride bounds the
# window count (at most 72,000 in a 1 h session), the length the frames per window.
PARAM_RANGES = {"length_s": (0.1, 3600.0), "stride_s": (0.05, 3600.0), "min_coverage": (0.0, 1.0)}


@dataclass(frozen=True)
class WindowParams:
    length_s: float = DEFAULT_LENGTH_S
    stride_s: float = DEFAULT_STRIDE_S
    min_coverage: float = DEFAULT_MIN_COVERAGE

    def __post_init__(self) -> None:
        for name, (low, high) in PARAM_RANGES.items():
            value = getattr(self, name)
            # `not low <= value <= high` also refuses NaN.
            if isinstance(value, bool) or not isinstance(value, Real) or not low <= float(value) <= high:
                raise ConfigError(f"window {name} {value!r} must be a number within [{low:g}, {high:g}]")
            object.__setattr__(self, name, float(value))  # frozen; floats, as the JSON documents hold

    def to_dict(self) -> dict[str, float]:
        return {"length_s": self.length_s, "stride_s": self.stride_s, "min_coverage": self.min_coverage}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> WindowParams:
        """Parameters read from a file (labels, dataset, run config); ConfigError names a missing or bad field."""
        missing = [name for name in PARAM_RANGES if name not in d] if isinstance(d, Mapping) else list(PARAM_RANGES)
        if missing:
            raise ConfigError(f"window parameters lack {missing[0]}; expected {', '.join(PARAM_RANGES)}")
        return cls(d["length_s"], d["stride_s"], d["min_coverage"])

    @classmethod
    def parse(cls, value: Any, field: str, error: ErrorType) -> WindowParams:
        """The parameters a stored document holds at `field`: `error` naming it for a value
        that is no dict, lacks a parameter or has one out of range."""
        d = mapping(value, field, error)  # outside the try: its message names the field already
        try:
            return cls.from_dict(d)
        except ConfigError as err:
            raise error(f"{field}: {err}") from err


@dataclass(frozen=True)
class SensorSpan:
    """Frames [start, stop) of one sensor inside a window."""

    start: int
    stop: int
    coverage: float


@dataclass(frozen=True)
class Window:
    id: int
    start_s: float  # seconds from session start
    end_s: float
    spans: dict[str, SensorSpan]
    low_quality: bool
    reasons: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: id, start_s, end_s, low_quality, reasons, spans {sensor: {start, stop, coverage}}."""
        d = asdict(self)
        d["reasons"] = list(self.reasons)
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Window:
        """The window `to_dict` wrote (a dataset's stored windows, validated by its schema)."""
        spans = {s: SensorSpan(int(v["start"]), int(v["stop"]), float(v["coverage"])) for s, v in d["spans"].items()}
        return cls(int(d["id"]), float(d["start_s"]), float(d["end_s"]), spans, bool(d["low_quality"]), tuple(d["reasons"]))


@dataclass(frozen=True, kw_only=True)
class SessionGroup:
    """A session inside a dataset: its attributes as captured, the sha256 of each array's
    chunks (`chunk_hashes`, by "sensor/array"), its windows, its labels (the labels
    document, read by labels.LabelState) and one split name per window."""

    schema_version: str
    session: SessionRecord
    content_hash: str
    chunk_hashes: Mapping[str, tuple[str, ...]]
    windows: tuple[Window, ...]
    labels: Mapping[str, Any]
    splits: tuple[str, ...] = ()

    @classmethod
    def new(
        cls,
        session: SessionRecord,
        content_hash: str,
        chunk_hashes: Mapping[str, list[str]],
        windows: list[Window],
        labels: Mapping[str, Any],
    ) -> SessionGroup:
        """A session's group before its windows are split (`resplit` splits them)."""
        return cls(
            schema_version=schema_version(SCHEMA_NAME),
            session=session,
            content_hash=content_hash,
            chunk_hashes={k: tuple(v) for k, v in chunk_hashes.items()},
            windows=tuple(windows),
            labels=labels,
        )

    @classmethod
    def from_json(cls, doc: Any, source: str) -> SessionGroup:
        _check_document(doc, SESSION_SCHEMA_ID, source)
        windows = tuple(Window.from_dict(w) for w in doc["windows"])
        if doc["splits"]:  # empty until the first split, as `new` leaves it
            same_length(f"{source}: windows and splits", DatasetError, windows=windows, splits=doc["splits"])
        return cls(
            schema_version=doc["schema_version"],
            session=SessionRecord.from_json(doc["session"], f"{source} session", DatasetError),
            content_hash=doc["content_hash"],
            chunk_hashes={k: tuple(v) for k, v in doc["chunk_hashes"].items()},
            windows=windows,
            labels=doc["labels"],
            splits=tuple(doc["splits"]),
        )

    def to_json(self) -> dict[str, Any]:
        return {
            "schema": SESSION_SCHEMA_ID,
            "schema_version": self.schema_version,
            "session": self.session.to_json(),
            "content_hash": self.content_hash,
            "chunk_hashes": {k: list(v) for k, v in self.chunk_hashes.items()},
            "windows": [w.to_dict() for w in self.windows],
            "labels": copy.deepcopy(dict(self.labels)),
            "splits": list(self.splits),
        }


@dataclass(frozen=True, kw_only=True)
class SessionEntry:
    """A session's line in the dataset's root: what identifies it and what its capture was.
    `folder` is where it was added from (stored as "source"); `sensors` the sensors' entries."""

    content_hash: str
    label: str | None
    added_at: str
    folder: str
    status: str
    capture_stats: Mapping[str, Any]
    sensors: Mapping[str, Any]
    n_windows: int

    @classmethod
    def from_json(cls, doc: Mapping[str, Any]) -> SessionEntry:
        return cls(
            content_hash=doc["content_hash"],
            label=doc["label"],
            added_at=doc["added_at"],
            folder=doc["source"],
            status=doc["status"],
            capture_stats=doc["capture_stats"],
            sensors=doc["sensors"],
            n_windows=doc["n_windows"],
        )

    @classmethod
    def of(cls, session: SessionRecord, folder: str, content_hash: str, n_windows: int, added_at: str) -> SessionEntry:
        return cls(
            content_hash=content_hash,
            label=session.label,
            added_at=added_at,
            folder=folder,
            status=session.status,
            capture_stats={n: s.to_json() for n, s in session.stats.items()},
            sensors={n: s.to_json() for n, s in session.sensors.items()},
            n_windows=n_windows,
        )

    def to_json(self) -> dict[str, Any]:
        return {
            "content_hash": self.content_hash,
            "label": self.label,
            "added_at": self.added_at,
            "source": self.folder,
            "status": self.status,
            "capture_stats": copy.deepcopy(dict(self.capture_stats)),
            "sensors": copy.deepcopy(dict(self.sensors)),
            "n_windows": self.n_windows,
        }


@dataclass(frozen=True, kw_only=True)
class SplitSummary:
    """Split mode per class, windows dropped at block edges, window counts ("class/split" -> n)."""

    modes: Mapping[str, str] = field(default_factory=dict)
    dropped_windows: int = 0
    windows: Mapping[str, int] = field(default_factory=dict)

    @classmethod
    def from_json(cls, doc: Mapping[str, Any]) -> SplitSummary:
        return cls(modes=dict(doc["modes"]), dropped_windows=doc["dropped_windows"], windows=dict(doc["windows"]))

    def to_json(self) -> dict[str, Any]:
        return {"modes": dict(self.modes), "dropped_windows": self.dropped_windows, "windows": dict(self.windows)}


@dataclass(frozen=True, kw_only=True)
class ModalityStats:
    """Statistics of one modality's valid pixels over the train split; the moments and
    quantiles are None where the split holds no valid pixel."""

    n_frames: int
    n_pixels: int
    n_invalid: int
    mean: float | None = None
    std: float | None = None
    min: float | None = None
    max: float | None = None
    q01: float | None = None
    q50: float | None = None
    q99: float | None = None

    @classmethod
    def from_json(cls, doc: Mapping[str, Any]) -> ModalityStats:
        moments: dict[str, float | None] = {k: doc.get(k) for k in _MOMENTS}
        return cls(n_frames=doc["n_frames"], n_pixels=doc["n_pixels"], n_invalid=doc["n_invalid"], **moments)

    def to_json(self) -> dict[str, Any]:
        doc = {"n_frames": self.n_frames, "n_pixels": self.n_pixels, "n_invalid": self.n_invalid}
        return doc | {k: getattr(self, k) for k in _MOMENTS if getattr(self, k) is not None}


_MOMENTS = ("mean", "std", "min", "max", "q01", "q50", "q99")


@dataclass(frozen=True, kw_only=True)
class Release:
    version: str
    message: str
    at: str

    def to_json(self) -> dict[str, Any]:
        return {"version": self.version, "message": self.message, "at": self.at}


@dataclass(frozen=True, kw_only=True)
class DatasetRecord:
    """A dataset's root document. `split_params` is the SplitParams document (dataset/repo.py
    builds the typed parameters from it); `label_policy` is None in versions made before it
    was recorded; `release` None on main's head between tags."""

    schema_version: str
    saeda_version: str
    task: str
    created_at: str
    window_params: WindowParams
    split_params: Mapping[str, Any]
    sessions: Mapping[str, SessionEntry]
    splits: SplitSummary
    stats: Mapping[str, ModalityStats]
    stats_key: str
    release: Release | None
    label_policy: str | None = None

    @classmethod
    def from_json(cls, doc: Any, source: str) -> DatasetRecord:
        _check_document(doc, SCHEMA_ID, source)
        release = doc["release"]
        return cls(
            schema_version=doc["schema_version"],
            saeda_version=doc["saeda_version"],
            task=doc["task"],
            created_at=doc["created_at"],
            window_params=WindowParams.parse(doc["window_params"], f"{source}: window_params", DatasetError),
            split_params=dict(doc["split_params"]),
            sessions={sid: SessionEntry.from_json(e) for sid, e in doc["sessions"].items()},
            splits=SplitSummary.from_json(doc["splits"]),
            stats={m: ModalityStats.from_json(s) for m, s in doc["stats"].items()},
            stats_key=doc["stats_key"],
            release=None if release is None else Release(**release),
            label_policy=doc.get("label_policy"),
        )

    def to_json(self) -> dict[str, Any]:
        doc = {
            "schema": SCHEMA_ID,
            "schema_version": self.schema_version,
            "saeda_version": self.saeda_version,
            "task": self.task,
            "created_at": self.created_at,
            "window_params": self.window_params.to_dict(),
            "split_params": dict(self.split_params),
            "sessions": {sid: e.to_json() for sid, e in self.sessions.items()},
            "splits": self.splits.to_json(),
            "stats": {m: s.to_json() for m, s in self.stats.items()},
            "stats_key": self.stats_key,
            "release": None if self.release is None else self.release.to_json(),
        }
        if self.label_policy is not None:
            doc["label_policy"] = self.label_policy
        return doc


def _check_document(doc: Any, schema_id: str, source: str) -> None:
    """The schema id, a major version this package reads, then the schema."""
    found = doc.get("schema") if isinstance(doc, Mapping) else type(doc).__name__
    if found not in (SCHEMA_ID, SESSION_SCHEMA_ID):
        raise DatasetError(f"{source}: attribute schema is {found!r}, expected {SCHEMA_ID!r}")
    if found != schema_id:
        raise DatasetError(f"{source}: attribute schema is {found!r}, expected {schema_id!r}")
    check_schema_version(SCHEMA_NAME, doc.get("schema_version", "0"), source)
    validate(doc, SCHEMA_NAME, source)
