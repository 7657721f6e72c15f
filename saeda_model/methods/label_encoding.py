"""A model's label encoding: class names, or regression values and their groups.

`LabelEncoding.fit` learns it from the training labels of a problem ("classification"
or "regression", the kind of labels; the lab's task, floor or sandpaper, is the
dataset's): class codes for classification; standardised values for regression, plus
the groups the class-wise terms align (one per distinct value, or equal-count bins of
continuous values). A checkpoint stores it as "fitted.targets" (keys kept on disk).
"""

from __future__ import annotations

import reprlib
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from saeda_model.methods.checks import ModelError, as_dict, finite

PROBLEMS = ("classification", "regression")


# Regression labels with more distinct values than this are continuous: the class-wise
# terms (SAEDA's matching and MMD) then group them into this many equal-count bins.
MAX_GROUPS = 16


@dataclass(frozen=True)
class LabelEncoding:
    """Fitted encoding of one problem's labels."""

    problem: str
    levels: tuple[Any, ...]  # classes, or the regression groups: unique values, or bin medians
    mean: float = 0.0
    std: float = 1.0
    edges: tuple[float, ...] = ()  # continuous regression: inner edges of the group bins

    @classmethod
    def fit(cls, problem: str, *ys: np.ndarray) -> LabelEncoding:
        if problem not in PROBLEMS:
            raise ModelError(f"task {problem!r}: use one of {', '.join(PROBLEMS)}")
        y = np.concatenate([np.asarray(v).ravel() for v in ys])
        try:
            levels = np.unique(y)
        except TypeError as e:
            raise ModelError(f"labels {y[:5].tolist()}...: labels must be of one sortable kind ({e})") from e
        if problem == "classification":
            return cls(problem, tuple(levels.tolist()))
        y = _as_float(y)
        std, values = float(y.std()) or 1.0, np.unique(y)
        if len(values) <= MAX_GROUPS:  # discrete values (the sandpaper grits): a group per value
            return cls(problem, tuple(values.tolist()), float(y.mean()), std)
        edges = np.unique(np.quantile(y, np.arange(1, MAX_GROUPS) / MAX_GROUPS))
        bins = np.digitize(y, edges)
        medians = tuple(float(np.median(y[bins == b])) for b in range(len(edges) + 1))
        return cls(problem, medians, float(y.mean()), std, tuple(edges.tolist()))

    @property
    def n_outputs(self) -> int:
        return len(self.levels) if self.problem == "classification" else 1

    def encode(self, y: np.ndarray) -> torch.Tensor:
        """Class codes (int64) or standardised values (float32, shape (N, 1))."""
        if self.problem == "classification":
            return torch.from_numpy(self._codes(np.asarray(y).ravel()))
        y = (_as_float(y) - self.mean) / self.std
        return torch.from_numpy(y.astype(np.float32).reshape(-1, 1))

    def groups(self, y: np.ndarray) -> torch.Tensor:
        """Integer group ids for class-wise alignment: class codes, unique-value index, or
        (continuous regression values) the bin of each value."""
        y = np.asarray(y).ravel()
        if self.edges:
            return torch.from_numpy(np.digitize(_as_float(y), np.asarray(self.edges)).astype(np.int64))
        return torch.from_numpy(self._codes(y if self.problem == "classification" else _as_float(y)))

    def loss(self, outputs: torch.Tensor, encoded: torch.Tensor) -> torch.Tensor:
        """Categorical cross-entropy on logits, or mean squared error."""
        if self.problem == "classification":
            return F.cross_entropy(outputs, encoded)
        return F.mse_loss(outputs, encoded)

    def decode(self, outputs: torch.Tensor) -> np.ndarray:
        """Head outputs -> labels of the kind given to fit, or floats in label units."""
        out = outputs.detach().cpu()
        if self.problem == "classification":
            labels: np.ndarray = np.asarray(self.levels)[out.argmax(dim=1).numpy()]
            return labels
        return out[:, 0].double().numpy() * self.std + self.mean

    def to_dict(self) -> dict[str, Any]:
        return {"task": self.problem, "levels": list(self.levels), "mean": self.mean, "std": self.std, "edges": list(self.edges)}

    @classmethod
    def from_dict(cls, d: Any) -> LabelEncoding:
        """The encoding `to_dict` wrote; ModelError names the field (fitted.targets.*) of a damaged one."""
        d = as_dict(d, "fitted.targets")
        if d.get("task") not in PROBLEMS:
            raise ModelError(f"fitted.targets.task: {reprlib.repr(d.get('task'))}, expected one of {', '.join(PROBLEMS)}")
        levels = d.get("levels")
        if (
            not isinstance(levels, list)
            or not levels
            or len({type(v) for v in levels}) != 1
            or type(levels[0]) not in (str, int, float, bool)
        ):
            raise ModelError(f"fitted.targets.levels: {reprlib.repr(levels)}, expected a list of labels of one kind (strings or numbers)")
        mean, std = finite([d.get("mean"), d.get("std")], "fitted.targets.mean/std", 2)
        if std <= 0:
            raise ModelError(f"fitted.targets.std: {std}, expected > 0")
        edges = d.get("edges", [])  # absent in checkpoints from before continuous values
        if not isinstance(edges, list) or len(edges) >= MAX_GROUPS or edges != sorted(finite(edges, "fitted.targets.edges", len(edges))):
            raise ModelError(f"fitted.targets.edges: {reprlib.repr(edges)}, expected fewer than {MAX_GROUPS} increasing numbers")
        return cls(d["task"], tuple(levels), mean, std, tuple(float(e) for e in edges))

    def _codes(self, y: np.ndarray) -> np.ndarray:
        levels = np.asarray(self.levels)
        codes = np.searchsorted(levels, y)
        codes = np.clip(codes, 0, len(levels) - 1)
        unknown = levels[codes] != y
        if np.any(unknown):
            raise ModelError(f"label {y[unknown][0].tolist()!r}: not among the labels seen in training {list(self.levels)}")
        return codes.astype(np.int64)


def _as_float(y: np.ndarray) -> np.ndarray:
    try:
        y = np.asarray(y, dtype=np.float64).ravel()
    except (TypeError, ValueError) as err:
        raise ModelError("regression labels must be numbers (e.g. roughness in micrometres)") from err
    if not np.all(np.isfinite(y)):
        raise ModelError("regression labels contain NaN or inf: drop or fix those windows")
    return y
