"""Scores of predictions (scikit-learn's metrics) and the predictions file of a run."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from sklearn import metrics as skm


def score(problem: str, y_true: np.ndarray, y_pred: np.ndarray) -> dict[str, Any]:
    """Classification: accuracy, macro F1, per-class precision/recall/F1/support and the
    confusion matrix (rows: truth, columns: prediction, in `labels` order).
    Regression: R^2, MSE, MAE (label units). "kind" (the key on disk) is the problem."""
    if problem == "regression":
        y_true, y_pred = np.asarray(y_true, float), np.asarray(y_pred, float)
        return {
            "kind": problem,
            "n": len(y_true),
            "r2": float(skm.r2_score(y_true, y_pred)),
            "mse": float(skm.mean_squared_error(y_true, y_pred)),
            "mae": float(skm.mean_absolute_error(y_true, y_pred)),
        }
    y_true, y_pred = np.asarray(y_true).astype(str), np.asarray(y_pred).astype(str)
    labels = sorted(str(v) for v in set(y_true) | set(y_pred))
    p, r, f, s = skm.precision_recall_fscore_support(y_true, y_pred, labels=labels, zero_division=0)
    per_class = {
        lab: {"precision": float(p[i]), "recall": float(r[i]), "f1": float(f[i]), "support": int(s[i])} for i, lab in enumerate(labels)
    }
    return {
        "kind": problem,
        "n": len(y_true),
        "accuracy": float(skm.accuracy_score(y_true, y_pred)),
        "macro_f1": float(skm.f1_score(y_true, y_pred, labels=labels, average="macro", zero_division=0)),
        "per_class": per_class,
        "labels": labels,
        "confusion_matrix": skm.confusion_matrix(y_true, y_pred, labels=labels).tolist(),
    }


def headline(metrics: dict[str, Any]) -> float:
    """The one number a table shows: accuracy, or R^2 for regression."""
    return float(metrics["r2"] if metrics["kind"] == "regression" else metrics["accuracy"])


def write_predictions(path: Path, table: pd.DataFrame, y_true: np.ndarray, y_pred: np.ndarray, unit: str = "") -> None:
    """One row per test window; regression values carry their `unit` in a column."""
    out = table[["session_id", "window", "start_s", "end_s"]].copy()
    out["truth"], out["prediction"] = y_true, y_pred
    if unit:
        out["unit"] = unit
    out.to_csv(path, index=False)
