"""Signs that a fitted model has collapsed, said as warnings instead of left to a reader.

A model that predicts one class for every window, or whose bottleneck units are
dead (constant over the windows), scores something, but the score means little: the
CLI prints these and `metrics.json` keeps them under "warnings". A source-only score
near or below chance is what that baseline should get, and is said so too.
"""

from __future__ import annotations

import numpy as np

DEAD_SHARE = 0.5  # warn when more than this share of bottleneck units never vary


def collapse_warnings(kind: str, y_pred: np.ndarray, features: np.ndarray) -> list[str]:
    """Warnings about predictions (N,) and target bottleneck features (N, D) of test windows."""
    warnings = []
    y_pred = np.asarray(y_pred)
    if kind == "classification" and len(y_pred) > 1 and len(set(y_pred.tolist())) == 1:
        warnings.append(f"collapsed: the model predicts {str(y_pred[0])!r} for every one of {len(y_pred)} test windows")
    if kind == "regression" and len(y_pred) > 1 and np.ptp(y_pred.astype(float)) < 1e-9:
        warnings.append(f"collapsed: the model predicts {float(y_pred[0]):.4g} for every one of {len(y_pred)} test windows")
    feats = np.asarray(features, dtype=np.float64).reshape(len(features), -1)
    if len(feats) > 1 and feats.shape[1]:
        dead = float(np.mean(feats.std(axis=0) < 1e-8))
        if dead > DEAD_SHARE:
            warnings.append(f"collapsed bottleneck: {dead:.0%} of its {feats.shape[1]} units are constant over the test windows")
    return warnings


def source_only_note(source: str, target: str, kind: str, n_classes: int | None = None) -> str:
    """Why a source-only score is low: the model never saw the sensor it is scored on, so
    near or below chance (it predicts few classes on foreign inputs) is what it should get."""
    if kind == "regression":
        expected = "at or below a constant prediction (R^2 <= 0)"
    else:
        expected = f"near or below chance ({f'1/{n_classes} = {1 / n_classes:.3f}' if n_classes else '1 / the number of classes'})"
    return f"source-only: trained on {source} alone and scored on {target}, a sensor it never saw: expected {expected}; it is the floor that adaptation starts from"
