"""`select_for_budget`: the K windows of a dataset to label first, for `saeda label suggest
TARGET --budget K` (the lab side calls it through the `saeda.label_budget` entry point,
so it never imports saeda_model).

The candidates are the train-split windows without a label; windows labelled already
count as labelled (covered, or the training set of a model-driven strategy). The
strategy is the one tools/bench_selection.py kept (`KEPT`; docs/decisions.md, D-15).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from saeda_collect.dataset.reader import DatasetVersion, open_version
from saeda_collect.errors import ConfigError
from saeda_model.data import WindowDataset
from saeda_model.selection.rounds import STRATEGIES, Fits, Pool, Round
from saeda_model.selection.strategies import Overlaps
from saeda_model.transform import ViewSpec, WindowTransform

# The benchmark's verdict: ProbCover's picks beat random's beyond the seeds' spread for the
# rig's model (Distill); margin and disagreement did not (docs/decisions.md, D-15).
KEPT = "probcover"
VIEW = ViewSpec("meanstd", (32, 32))  # the images the benchmark measured on
SENSORS = ("lidar", "radar")  # teacher (the rig's rich sensor), student (the robot's)


def select_for_budget(target: str, budget: int, *, run: str | None = None, seed: int = 0) -> list[dict[str, Any]]:
    """The `budget` train-split windows of dataset `target` (a folder, PATH@TAG, a pack or
    s3://) to label first, best first: [{"session_id", "window", "why"}], `why` one line
    naming the strategy and its score. `run`: a run folder whose sensors (source as the
    teacher, target as the student) and view make the images, instead of lidar and radar
    at 32x32. Seeded: the same call gives the same windows. A bad budget or target is a
    one-line SaedaError."""
    if budget < 1:
        raise ConfigError(f"--budget {budget}: ask for at least 1 window")
    version = open_version(target)
    transform, sensors = _transform(version, run)
    train = WindowDataset(version, transform, split="train", include_unlabelled=True)
    unlabelled = int((~train.labelled).sum())
    if budget > unlabelled:
        raise ConfigError(f"--budget {budget}: {target} has {unlabelled} train-split windows without a label; ask for at most that many")
    train.decode()
    pool = split_pool(version, train, sensors)
    rows = np.flatnonzero(train.labelled)
    picked, why = STRATEGIES[KEPT](Round(pool, rows, train.labels(rows), budget, seed, Fits(pool, seed)))
    table = train.table
    return [{"session_id": str(table.session_id[i]), "window": int(table.window[i]), "why": w} for i, w in zip(picked, why, strict=True)]


def _transform(version: DatasetVersion, run: str | None) -> tuple[WindowTransform, tuple[str, str]]:
    """The window transform and the (teacher, student) sensors: the run's, or the defaults."""
    sensors, view = SENSORS, VIEW
    if run is not None:
        from saeda_model.run_config import read_run_config

        spec = read_run_config(run).spec
        sensors, view = (spec.source, spec.target), spec.view
    return WindowTransform.for_version(version, sorted(set(sensors)), view), sensors


def split_pool(version: DatasetVersion, train: WindowDataset, sensors: tuple[str, str] = SENSORS) -> Pool:
    """The decoded windows of `train` as a selection pool, `sensors` = (teacher, student)."""
    table = train.table
    overlaps = Overlaps(
        table["session_id"].astype("category").cat.codes.to_numpy(), table["start_s"].to_numpy(float), version.window_params.length_s
    )
    teacher, student = (np.asarray(train.arrays(s)) for s in sensors)
    return Pool(teacher, student, overlaps, len(version.task.labels), sensors)
