"""A trained run applied to new data: its test split again, or a session (scores: metrics.py).

metrics = evaluate_run("runs/saeda-5")                  # re-scores the run's test split
table = predict_session("runs/saeda-5", "sessions/20261212T...")   # one row per window
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from saeda_collect.errors import ConfigError, DatasetError
from saeda_collect.session.reader import Session
from saeda_collect.session.view import SessionView
from saeda_collect.tasks import get_task
from saeda_collect.windows import compute_windows
from saeda_model.data import WindowDataset
from saeda_model.diagnostics import shared_scene_notes
from saeda_model.metrics import score
from saeda_model.preflight import open_release
from saeda_model.run import CHECKPOINT
from saeda_model.run_config import CONFIG, RunConfig, method_class, read_run_config
from saeda_model.transform import WindowTransform


def load_model(run_dir: str | Path) -> tuple[Any, RunConfig, WindowTransform]:
    """The fitted method of a run folder, its config.json, and the transform its inputs need.
    A damaged or crafted run folder is one error naming the file and the field."""
    config = read_run_config(run_dir)
    spec, checkpoint = config.spec, Path(run_dir) / CHECKPOINT
    model = method_class(spec.method).from_checkpoint(checkpoint)
    if not model.inputs:
        raise ConfigError(f"{run_dir}: its model.pt holds no window transform (made by an older saeda); train it again")
    try:
        transform = WindowTransform.from_dict(model.inputs, field="inputs")
    except DatasetError as e:
        raise ConfigError(f"checkpoint {checkpoint}: {e}") from e
    if spec.target not in transform.sensors:
        raise ConfigError(
            f"checkpoint {checkpoint}: inputs.sensors has no {spec.target!r}, the sensor that {Path(run_dir) / CONFIG} spec.target names"
        )
    images, trained = transform.input_shape(spec.target), model.fitted.shapes.get("target")
    if images != trained:
        raise ConfigError(
            f"checkpoint {checkpoint}: fitted.shapes.target is {trained}, but its inputs make {spec.target} images of {images}"
        )
    return model, config, transform


def evaluate_run(run_dir: str | Path, dataset: str | None = None) -> dict[str, Any]:
    """Scores of a run on the test split of its dataset version (or of `dataset`, whose
    windows, sensors and frame shapes must be the run's)."""
    model, config, transform = load_model(run_dir)
    spec = config.spec
    version = open_release(dataset or spec.dataset)
    if version.task.name != config.trained_on.task:
        raise ConfigError(f"{version.address} is a {version.task.name} dataset; the run {run_dir} predicts {config.trained_on.task}")
    robot = transform.restricted([spec.target])
    robot.check_applies_to(WindowTransform.for_version(version, [spec.target], robot.view))
    test = WindowDataset(version, robot, split="test")
    if len(test) == 0:
        raise ConfigError(f"{version.address}: the test split has no windows to evaluate on")
    truth = test.labels()
    metrics = score(version.task.kind, truth, model.predict(test.arrays(spec.target))) | {"warnings": []}
    notes = [unseen_class_notes(model.fitted.encoding.levels, truth)] if version.task.kind == "classification" else []
    if config.train_sessions is not None:  # runs made before it was recorded are scored without the check
        notes.append(shared_scene_notes(list(config.train_sessions), test.table["session_id"]))
    for note in notes:
        metrics["warnings"] += note.pop("warnings")
        metrics |= note
    return metrics | {"dataset": str(version.address), "direction": f"{spec.source} -> {spec.target}", "method": spec.method}


def unseen_class_notes(trained: tuple[Any, ...], truth: np.ndarray) -> dict[str, Any]:
    """The test windows' classes that the model was never trained on (another version's
    classes), and the warning that says so: their windows can only be scored wrong."""
    known = sorted(str(c) for c in trained)
    unseen = sorted({str(c) for c in truth} - set(known))
    warning = f"the model was trained on {len(known)} classes ({', '.join(known)}); the test split has {', '.join(unseen)}, which it can never predict"
    return {"unseen_classes": unseen, "warnings": [warning] if unseen else []}


def session_images(session: SessionView, sensor: str, transform: WindowTransform) -> tuple[pd.DataFrame, np.ndarray]:
    """Every window of a session (a folder or one in a dataset; low quality flagged, not dropped) and its images,
    windowed by the same code as curation with the run's window parameters."""
    if sensor not in session.sensors:
        raise ConfigError(f"{session.path}: no sensor {sensor!r} (has {', '.join(session.sensors)})")
    windows = compute_windows(session, transform.window)
    if not windows:
        raise ConfigError(f"{session.path}: shorter than one {transform.window.length_s:g} s window; record a longer session")
    images = [transform.window_image(session, sensor, w.spans[sensor].start, w.spans[sensor].stop, w.start_s) for w in windows]
    rows = [{"window": w.id, "start_s": w.start_s, "end_s": w.end_s, "low_quality": w.low_quality} for w in windows]
    return pd.DataFrame(rows), np.stack(images)


def predict_session(run_dir: str | Path, session_path: str | Path) -> pd.DataFrame:
    """One prediction per window of a session folder, from the run's target sensor alone."""
    model, config, transform = load_model(run_dir)
    spec = config.spec
    session = Session(session_path)
    if session.task != config.trained_on.task:
        raise ConfigError(f"{session.path} is a {session.task} session; the run {run_dir} predicts {config.trained_on.task}")
    table, images = session_images(session, spec.target, transform.restricted([spec.target]))
    table["prediction"] = model.predict(images)
    if get_task(session.task).unit:
        table["unit"] = get_task(session.task).unit
    return table
