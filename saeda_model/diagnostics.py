"""Signs that a score means less than it seems, said as warnings instead of left to a reader.

A model that predicts one class for every window scores something, but the score
means little; so does a score on test windows from sessions the run trained on. The
CLI prints these and `metrics.json` keeps them under "warnings". A source-only score
near or below chance is what that baseline should get, and is said so too.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np


def collapse_warnings(problem: str, y_pred: np.ndarray) -> list[str]:
    """Warnings about the predictions (N,) of test windows: one class (or one value) for all.
    The share of constant bottleneck units is not read: healthy runs keep most of their
    ReLU units at 0 (docs/decisions.md, D-16)."""
    warnings = []
    y_pred = np.asarray(y_pred)
    if problem == "classification" and len(y_pred) > 1 and len(set(y_pred.tolist())) == 1:
        warnings.append(f"collapsed: the model predicts {str(y_pred[0])!r} for every one of {len(y_pred)} test windows")
    if problem == "regression" and len(y_pred) > 1 and np.ptp(y_pred.astype(float)) < 1e-9:
        warnings.append(f"collapsed: the model predicts {float(y_pred[0]):.4g} for every one of {len(y_pred)} test windows")
    return warnings


def source_only_note(source: str, target: str, problem: str, n_classes: int | None = None) -> str:
    """Why a source-only score is low: the model never saw the sensor it is scored on, so
    near or below chance (it predicts few classes on foreign inputs) is what it should get."""
    if problem == "regression":
        expected = "at or below a constant prediction (R^2 <= 0)"
    else:
        expected = f"near or below chance ({f'1/{n_classes} = {1 / n_classes:.3f}' if n_classes else '1 / the number of classes'})"
    return f"source-only: trained on {source} alone and scored on {target}, a sensor it never saw: expected {expected}; it is the floor that adaptation starts from"


def shared_scene_notes(trained_sessions: Iterable[str], test_sessions: Iterable[str]) -> dict[str, Any]:
    """The test windows' sessions that also gave the run training windows, and the warning
    that says so. A version splits each session into time blocks where a class has under 3
    sessions (and another version may have drawn other splits): such test windows come
    from the scenes the model trained on, and score higher than new scenes would."""
    tested = sorted(set(test_sessions))
    shared = sorted(set(tested) & set(trained_sessions))
    warning = (
        f"{len(shared)} of the {len(tested)} test sessions also gave this run training windows (block splits: too few sessions "
        "per class to hold whole sessions out), so its test windows share scenes with training windows and the score "
        "overstates what new scenes would get; capture 3 or more sessions per class"
    )
    return {"test_sessions_in_training": shared, "warnings": [warning] if shared else []}
