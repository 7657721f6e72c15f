"""Sessions of the rig's shapes for the review tests, and a reader of .rrd files.

The reader uses the installed Rerun's own API (`rerun.chunk.RrdReader`): every
chunk of an entity is merged, temporal rows sorted by `session_time`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import rerun as rr
from session_clock import backdated_start

from saeda_collect.config import simulated_rig
from saeda_collect.devices.base import Frame, SensorInfo
from saeda_collect.records.session import Gap
from saeda_collect.session.writer import SessionWriter

LIDAR = SensorInfo("sim", "0", "0", (6, 16), "uint16", 17.0, "header")
RADAR = SensorInfo("sim", "0", "0", (5, 8), "uint8", 8.0, "after_trigger")
INVALID_CODES = (65300, 65400, 65500, 65530)


def lidar_frame(i: int, shape: tuple[int, ...]) -> np.ndarray:
    """Depth in mm that encodes its index, with the four invalid codes in row 0."""
    frame = np.full(shape, 1000 + i, dtype=np.uint16)
    frame[0, : len(INVALID_CODES)] = INVALID_CODES
    return frame


def radar_frame(i: int, shape: tuple[int, ...]) -> np.ndarray:
    return ((np.arange(np.prod(shape)).reshape(shape) + i) % 256).astype(np.uint8)


def make_session(
    out: Path,
    seconds: float = 12.0,
    *,
    label: str = "tiles",
    lidar_gap: tuple[float, float] | None = None,
    radar_lost: tuple[int, ...] = (),
) -> Path:
    """A complete floor session; frames at exact nominal times.

    lidar_gap=(from_s, to_s): lidar frames of that stretch are missing, the gap
    is in the stats and an unplug/reconnect pair is in the events, as the
    recorder writes them. radar_lost: radar counter values skipped (device drops).
    """
    writer = SessionWriter(out, rig=simulated_rig(), sensors={"lidar": LIDAR, "radar": RADAR}, task="floor", label=label)
    t0 = backdated_start(writer, seconds)
    for i in range(int(LIDAR.fps * seconds)):
        t = i / LIDAR.fps
        if lidar_gap is None or not lidar_gap[0] <= t < lidar_gap[1]:
            writer.add("lidar", Frame(lidar_frame(i, LIDAR.shape), t0 + round(t * 1e9), i))
    counters = [c for c in range(int(RADAR.fps * seconds) + len(radar_lost)) if c not in radar_lost]
    for i, counter in enumerate(counters[: int(RADAR.fps * seconds)]):
        writer.add("radar", Frame(radar_frame(i, RADAR.shape), t0 + round(i / RADAR.fps * 1e9), counter))
    if lidar_gap is not None:
        writer.add_gap("lidar", Gap(start_s=lidar_gap[0], end_s=lidar_gap[1], reason="unplugged"))
        writer.add_event("lidar", "unplug", lidar_gap[0], "USB device gone")
        writer.add_event("lidar", "reconnect", lidar_gap[1], "back on /dev/ttyACM0")
    if radar_lost:
        writer.update_stats("radar", device_drops=len(radar_lost))
    return writer.close()


@dataclass
class Entity:
    """What one entity holds: static components, and temporal rows sorted by session_time."""

    static: dict[str, Any] = field(default_factory=dict)
    rows: dict[str, list[Any]] = field(default_factory=dict)

    def times_s(self) -> np.ndarray:
        return np.asarray(self.rows["session_time"], dtype=np.int64) / 1e9

    def values(self, column: str) -> list[Any]:
        """The first instance of `column` per row (None where the row has none)."""
        return [v[0] if v else None for v in self.rows[column]]


def _column(batch: pa.RecordBatch, name: str) -> list[Any]:
    column = batch.column(name)
    if pa.types.is_duration(column.type):
        column = column.cast(pa.int64())
    return column.to_pylist()


def read_rrd(path: Path) -> dict[str, Entity]:
    """Entity path (no leading slash) -> Entity, for the first recording of the file."""
    merged: dict[str, dict[str, list[Any]]] = {}
    entities: dict[str, Entity] = {}
    for chunk in rr.chunk.RrdReader(path).stream():
        batch = chunk.to_record_batch()
        name = chunk.entity_path.lstrip("/")
        entity = entities.setdefault(name, Entity())
        columns = [n for n in batch.schema.names if n != "rerun.controls.RowId"]
        if chunk.is_static:
            entity.static.update({n: _column(batch, n)[-1] for n in columns})
            continue
        rows = merged.setdefault(name, {})
        for n in columns:
            rows.setdefault(n, []).extend(_column(batch, n))
    for name, rows in merged.items():
        order = np.argsort(rows["session_time"], kind="stable")
        entities[name].rows = {n: [v[i] for i in order] for n, v in rows.items()}
    return entities


def blueprint_components(path: Path) -> dict[str, dict[str, Any]]:
    """Entity path -> {component: value} of the blueprint stored in the file."""
    reader = rr.chunk.RrdReader(path)
    out: dict[str, dict[str, Any]] = {}
    for store in reader.blueprints():
        for chunk in reader.stream(store=store):
            batch = chunk.to_record_batch()
            comps = out.setdefault(chunk.entity_path.lstrip("/"), {})
            for n in batch.schema.names:
                if n != "rerun.controls.RowId":
                    comps[n] = batch.column(n).to_pylist()[-1]
    return out


def blueprint_views(path: Path) -> dict[str, tuple[str, str, list[str]]]:
    """View name -> (view class, origin, contents query) of the stored blueprint."""
    bp = blueprint_components(path)
    views = {}
    for key, comps in bp.items():
        if key.startswith("view/") and "ViewBlueprint:display_name" in comps:
            query = bp.get(f"{key}/ViewContents", {}).get("ViewContents:query", [])
            views[comps["ViewBlueprint:display_name"][0]] = (
                comps["ViewBlueprint:class_identifier"][0],
                comps["ViewBlueprint:space_origin"][0],
                query,
            )
    return views
