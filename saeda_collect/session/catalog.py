"""What `saeda session list` and `info` show: one summary per session folder."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from saeda_collect.config import simulation_settings
from saeda_collect.errors import SaedaError
from saeda_collect.session import layout
from saeda_collect.session.reader import Session
from saeda_collect.session.repair import sensor_frames_on_disk
from saeda_collect.session.verify import open_checked


def frames_held(session: Session, sensor: str) -> int:
    """The frames `sensor` really holds: a killed capture's arrays claim more (grown
    ahead of their chunks), so a session still marked recording is counted on disk, as
    `repair` and `verify` count it."""
    if session.status != layout.STATUS_RECORDING:
        return session.n_frames(sensor)
    return sensor_frames_on_disk(session.root, session.path, sensor)


def _sensor_summary(session: Session, sensor: str) -> dict[str, Any]:
    held = frames_held(session, sensor)
    t = session.seconds(sensor, held)  # only what is on disk
    span = float(t[-1] - t[0]) if t.size > 1 else 0.0
    stats, info = session.stats(sensor), session.info(sensor)
    return {
        "frames": held,
        "fps_nominal": session.fps(sensor),
        "fps_measured": round((t.size - 1) / span, 3) if span > 0 else None,
        "first_s": round(float(t[0]), 6) if t.size else None,
        "last_s": round(float(t[-1]), 6) if t.size else None,
        "max_interval_s": round(float(np.max(np.diff(t))), 6) if t.size > 1 else None,
        "shape": list(info.shape),
        "dtype": info.dtype,
        "model": info.model,
        "serial": info.serial,
        "modality": info.modality,
        "units": info.units,
        "invalid_min": info.invalid_min,
        "device_drops": stats.device_drops,
        "queue_drops": stats.queue_drops,
        "crc_errors": stats.crc_errors,
        "gaps": [g.to_json() for g in stats.gaps],
        "discarded_bytes": stats.discarded_bytes or 0,
        "warnings": list(stats.warnings or ()),  # what an import skipped or found odd (schema 1.3)
    }


def describe(path: str | Path) -> dict[str, Any]:
    """Everything `saeda session info` shows, as plain JSON-able data.

    `label` is None for a session captured --unlabelled; `simulation` holds the
    simulator's seed and surface (None for a real rig).
    """
    session = open_checked(path, recording_ok=True)
    record = session.record
    duration_s = record.clock.duration_s
    return {
        "path": str(session.path),
        "session_id": session.session_id,
        "status": session.status,
        "task": session.task,
        "label": session.label,
        "operator": record.operator,
        "note": record.note,
        "rig": record.rig_name,
        "simulation": simulation_settings(record.rig),
        "started": record.clock.start_iso,
        "duration_s": None if duration_s is None else round(duration_s, 3),
        "planned_duration_s": record.planned_duration_s,
        "saeda_version": record.saeda_version,
        "sensors": {s: _sensor_summary(session, s) for s in session.sensors},
        "events": [e.to_json() for e in session.events],
        "imported": record.imported,  # where `saeda session import` took it from; None when captured here
    }


def list_sessions(directory: str | Path) -> list[dict[str, Any]]:
    """One row per session folder directly under `directory`, oldest first.

    A folder that is not a readable session is listed with its error, so a
    broken capture is seen rather than skipped.
    """
    rows = []
    for path in sorted(p for p in Path(directory).iterdir() if (p / "zarr.json").is_file()):
        try:
            session = Session(path)
            rows.append(
                {
                    "path": str(path),
                    "session_id": session.session_id,
                    "status": session.status,
                    "task": session.task,
                    "label": session.label,
                    "started": session.record.clock.start_iso,
                    "frames": {s: frames_held(session, s) for s in session.sensors},
                    "error": None,
                }
            )
        except SaedaError as err:
            rows.append({"path": str(path), "session_id": path.name, "status": "unreadable", "error": str(err)})
    return sorted(rows, key=lambda r: r.get("started", ""))
