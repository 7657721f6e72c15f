"""A trained run's label and confidence for every window of a session: the suggestions'
segment labels (`saeda label suggest --run`), lent to the lab side through the
`saeda.window_predictors` entry point (pyproject.toml), which saeda_collect loads
without importing the trainer.

Classification: the predicted class and its softmax probability. Regression (sandpaper):
the task's label whose target is nearest the predicted value, no confidence.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import numpy as np

from saeda_collect.errors import ConfigError
from saeda_collect.session.view import SessionView
from saeda_collect.suggestions import WindowPrediction
from saeda_collect.tasks import get_task
from saeda_model.evaluate import load_model, session_images
from saeda_model.run import CHECKPOINT
from saeda_model.transform import WindowTransform


def predict_windows(run: str, session: SessionView) -> list[WindowPrediction]:
    """One prediction per window of `session`, windowed with the run's window parameters,
    from the run's target sensor alone."""
    checkpoint = Path(run) / CHECKPOINT
    model, task, sensor, transform = _loaded(str(Path(run).resolve()), checkpoint.stat().st_mtime_ns if checkpoint.is_file() else 0)
    if session.task != task:
        raise ConfigError(f"{session.path} is a {session.task} session; the run {run} predicts {task}")
    table, images = session_images(session, sensor, transform)
    labels, confidences = _labels(model, images, task)
    return [
        WindowPrediction(float(start), float(end), label, confidence)
        for start, end, label, confidence in zip(table["start_s"], table["end_s"], labels, confidences, strict=True)
    ]


@functools.lru_cache(maxsize=2)  # the sessions of one dataset share the run: load it once (again once it changes)
def _loaded(run_dir: str, checkpoint_mtime_ns: int) -> tuple[Any, str, str, WindowTransform]:
    model, config, transform = load_model(run_dir)
    return model, config.trained_on.task, config.spec.target, transform.restricted([config.spec.target])


def _labels(model: Any, images: np.ndarray, task: str) -> tuple[list[str], list[float | None]]:
    if get_task(task).kind == "classification":
        probabilities = model.predict_proba(images)
        levels = np.asarray(model.fitted.encoding.levels)
        return [str(c) for c in levels[probabilities.argmax(axis=1)]], [float(p) for p in probabilities.max(axis=1)]
    values = np.asarray(model.predict(images), dtype=np.float64)
    known = get_task(task).targets
    names, targets = list(known), np.array(list(known.values()))
    return [names[int(np.abs(targets - v).argmin())] for v in values], [None] * len(values)
