"""Builds small real session folders for the windows and labels tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from session_clock import backdated_start

from saeda_collect.config import simulated_rig
from saeda_collect.devices.base import Frame, SensorInfo
from saeda_collect.records.session import Gap
from saeda_collect.session.writer import SessionWriter

FPS = {"radar": 8.0, "lidar": 17.0}


def make_session(
    out: Path,
    seconds: float = 20.0,
    *,
    task: str = "floor",
    label: str = "tiles",
    drop: tuple[str, float, float] | None = None,
    gaps: list[tuple[str, float, float]] = (),
) -> Path:
    """A complete session of `seconds` of tiny synthetic frames at FPS.

    drop=(sensor, from_s, to_s) leaves that sensor's frames of the stretch out;
    gaps records (sensor, from_s, to_s) in the stats as the recorder would.
    """
    infos = {name: SensorInfo("sim", "0", "0", (2, 3), "uint8", fps, "arrival") for name, fps in FPS.items()}
    writer = SessionWriter(out, rig=simulated_rig(), sensors=infos, task=task, label=label)
    t0 = backdated_start(writer, seconds)
    for name, info in infos.items():
        for i in range(int(info.fps * seconds)):
            t = i / info.fps
            if drop and drop[0] == name and drop[1] <= t < drop[2]:
                continue
            writer.add(name, Frame(np.full(info.shape, i % 250, dtype=np.uint8), t0 + int(t * 1e9), i))
    for name, g0, g1 in gaps:
        writer.add_gap(name, Gap(start_s=g0, end_s=g1, reason="test gap"))
    return writer.close()
