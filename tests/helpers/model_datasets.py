"""Tiny learnable datasets for the trainer tests: class-dependent synthetic frames.

Lidar (8, 12) uint16 at 17 fps with invalid codes in a corner, radar (6, 10) uint8
at 8 fps; the class shifts both sensors' levels (radar noisier), so a model can learn.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from session_clock import backdated_start

from saeda_collect.config import simulated_rig
from saeda_collect.devices.base import Frame, SensorInfo
from saeda_collect.session.writer import SessionWriter
from saeda_collect.windows import WindowParams

LIDAR = SensorInfo("sim", "0", "0", (8, 12), "uint16", 17.0, "header")
RADAR = SensorInfo("sim", "0", "0", (6, 10), "uint8", 8.0, "after_trigger")
LABELS = ["tiles", "thick_carpet", "wet_tiles"]
GRITS = ["120", "320", "1000"]  # sandpaper: a regression task (roughness in micrometres)


def lidar_frame(rng: np.random.Generator, k: int, i: int) -> np.ndarray:
    data = (1000 + 300 * k + rng.normal(0, 30, LIDAR.shape)).astype(np.uint16)
    data[k % 8, :] += 200  # class-specific stripe
    data[0, :2] = 65300 + i % 3  # invalid-pixel codes: masked by the data pipeline
    return data


def radar_frame(rng: np.random.Generator, k: int) -> np.ndarray:
    return np.clip(60 + 40 * k + rng.normal(0, 25, RADAR.shape), 0, 255).astype(np.uint8)


def make_session(out: Path, label: str, seconds: float, seed: int, task: str = "floor", *, unlabelled: bool = False) -> Path:
    """Frames of class `label`; `unlabelled` stores no label (a session captured --unlabelled)."""
    writer = SessionWriter(
        out, rig=simulated_rig(), sensors={"lidar": LIDAR, "radar": RADAR}, task=task, label=None if unlabelled else label
    )
    t0 = backdated_start(writer, seconds)
    rng, k = np.random.default_rng(seed), (LABELS if task == "floor" else GRITS).index(label)
    for i in range(int(LIDAR.fps * seconds)):
        writer.add("lidar", Frame(lidar_frame(rng, k, i), t0 + int(i * 1e9 / LIDAR.fps), i))
    for i in range(int(RADAR.fps * seconds)):
        writer.add("radar", Frame(radar_frame(rng, k), t0 + int(i * 1e9 / RADAR.fps), i))
    return writer.close()


def build_dataset(
    root: Path,
    *,
    sessions_per_class: int = 3,
    seconds: float = 20.0,
    task: str = "floor",
    unlabelled_per_class: int = 0,
    window_params: WindowParams = WindowParams(),
) -> Path:
    """root/ds tagged 1.0.0: `sessions_per_class` sessions per label, split by session
    (floor: LABELS; sandpaper: GRITS), plus `unlabelled_per_class` sessions per label
    stored without a label (their windows are train-split pairs)."""
    from saeda_collect.dataset import add_sessions, init_dataset, tag_version

    paths = [
        make_session(root / "sessions", label, seconds, seed=10 * k + j, task=task, unlabelled=j >= sessions_per_class)
        for k, label in enumerate(LABELS if task == "floor" else GRITS)
        for j in range(sessions_per_class + unlabelled_per_class)
    ]
    path = root / "ds"
    init_dataset(path, task, window_params=window_params)
    add_sessions(path, paths)
    tag_version(path, "1.0.0", "test release")
    return path


def train_run(root: Path, ds: Path, name: str, *options: str) -> tuple[Path, str]:
    """`saeda train DS@1.0.0 OPTIONS --out root/runs/NAME` through CliRunner: the run folder and the output."""
    from typer.testing import CliRunner

    from saeda_collect.cli.main import app

    run = root / "runs" / name
    result = CliRunner().invoke(app, ["train", f"{ds}@1.0.0", *options, "--out", str(run)])
    assert result.exit_code == 0, result.output
    return run, result.output
