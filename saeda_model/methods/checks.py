"""Checks of what a model is given: images, labels and the fields of a stored model.

Every check raises `ModelError` naming the argument or field and what was expected,
so a damaged checkpoint or a wrong array shape is one line that says where.
"""

from __future__ import annotations

import reprlib
from typing import Any

import numpy as np

from saeda_collect.errors import SaedaError
from saeda_collect.records.fields import finite_list, is_a, mapping
from saeda_model.rows import Rows

Images = np.ndarray | Rows  # (N, C, H, W): in memory, memory-mapped, or rows of either


class ModelError(SaedaError, ValueError):
    """Training data, a setting or a checkpoint is unusable by a model."""


def check_images(X: Images, name: str) -> Images:
    """X as a numpy (N, C, H, W) array (or `Rows`, left unread) with N >= 1 and H, W >= 4, else ModelError."""
    X = X if isinstance(X, Rows) else np.asarray(X)
    if X.ndim != 4 or X.shape[0] < 1 or X.shape[2] < 4 or X.shape[3] < 4:
        raise ModelError(f"{name} has shape {X.shape}: expected (N, C, H, W) with N >= 1 and H, W >= 4")
    if not np.issubdtype(X.dtype, np.number):
        raise ModelError(f"{name} has dtype {X.dtype}: expected numbers")
    return X


def chw(X: Images) -> tuple[int, int, int]:
    """(C, H, W) of checked images (N, C, H, W)."""
    _, c, h, w = X.shape
    return c, h, w


def check_pair(X: Images, y: np.ndarray, name: str) -> tuple[Images, np.ndarray]:
    """Images and one label per image, named `X_{name}` and `y_{name}` in errors."""
    X, y = check_images(X, f"X_{name}"), np.asarray(y).ravel()
    if len(y) != len(X):
        raise ModelError(f"y_{name} has {len(y)} labels for {len(X)} images in X_{name}: give one label per image")
    return X, y


def as_dict(value: Any, field: str) -> dict[str, Any]:
    return mapping(value, field, ModelError)


def finite(values: Any, field: str, n: int) -> tuple[float, ...]:
    """`values` as floats: a list of n finite numbers, else ModelError naming the field."""
    return finite_list(values, field, ModelError, n)


def image_shape(value: Any, field: str) -> tuple[int, int, int]:
    if not (isinstance(value, list) and len(value) == 3 and all(is_a(v, int) for v in value) and value[0] >= 1 and min(value[1:]) >= 4):
        raise ModelError(f"{field}: {reprlib.repr(value)}, expected [C, H, W] with C >= 1 and H, W >= 4")
    return value[0], value[1], value[2]
