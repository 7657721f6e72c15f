"""Small synthetic sessions for the dataset tests (SessionWriter + seeded frames)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from session_clock import backdated_start

from saeda_collect.config import simulated_rig
from saeda_collect.devices.base import Frame, SensorInfo
from saeda_collect.session.writer import SessionWriter

LIDAR = SensorInfo("sim", "0", "0", (6, 16), "uint16", 17.0, "header")
RADAR = SensorInfo("sim", "0", "0", (6, 9), "uint8", 8.0, "after_trigger")


def make_session(out: Path, label: str, seconds: float = 30.0, *, task: str = "floor", seed: int = 0) -> Path:
    """A complete session of `seconds` with lidar (some invalid codes) and radar frames."""
    writer = SessionWriter(out, rig=simulated_rig(), sensors={"lidar": LIDAR, "radar": RADAR}, task=task, label=label)
    t0 = backdated_start(writer, seconds)
    rng = np.random.default_rng(seed)
    for name, info in (("lidar", LIDAR), ("radar", RADAR)):
        for i in range(int(info.fps * seconds)):
            high = 3000 if name == "lidar" else 255
            data = rng.integers(0, high, info.shape).astype(info.dtype)
            if name == "lidar":
                data[0, :2] = 65300 + i % 3  # invalid-pixel codes, excluded from statistics
            writer.add(name, Frame(data, t0 + int(i * 1e9 / info.fps), i))
    return writer.close()


def build_dataset(
    root: Path, labels: list[str], seconds: float = 30.0, *, task: str = "floor", tag: str | None = "1.0.0", at: str | None = None
) -> tuple[Path | str, list[Path]]:
    """A dataset at `at` (default root/ds; `s3://...` too) holding one session per label
    (seeded frames), tagged `tag`."""
    from saeda_collect.dataset import add_sessions, init_dataset, tag_version

    sessions = [make_session(root / "sessions", label, seconds, task=task, seed=i) for i, label in enumerate(labels)]
    path = at or root / "ds"
    init_dataset(path, task)
    add_sessions(path, sessions)
    if tag:
        tag_version(path, tag, "first release")
    return path, sessions
