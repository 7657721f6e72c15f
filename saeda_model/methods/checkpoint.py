"""A checkpoint file: read with `weights_only=True`, and checked field by field.

A checkpoint is a dict of plain tensors and JSON-able values (no pickled objects):
format, method, config (the method's settings), fitted, weights, history, inputs.
Everything here is a check of an untrusted file; rebuilding the model from it is
`Model.from_checkpoint`'s.
"""

from __future__ import annotations

import pickle
import reprlib
import warnings
from pathlib import Path
from typing import Any

import torch

from saeda_model.methods.checks import ModelError

CHECKPOINT_FORMAT = "saeda-model-checkpoint/1"
# What a checkpoint holds besides "format": field -> (types, what a message calls it).
CHECKPOINT_FIELDS: dict[str, tuple[type | tuple[type, ...], str]] = {
    "method": (str, "a method name"), "config": (dict, "a dict of settings"), "fitted": (dict, "a dict"),
    "weights": (dict, "a dict of tensors"), "history": (dict, "a dict"), "inputs": ((dict, type(None)), "a dict or null"),
}  # fmt: skip
OPTIONAL_FIELDS: dict[str, Any] = {"history": {}, "inputs": None}  # older checkpoints lack them


def read_checkpoint(path: Path) -> dict[str, Any]:
    """The document in `path`, loaded with weights_only=True; its fields are checked (`check_fields`)."""
    if not path.is_file():
        raise ModelError(f"checkpoint {path}: no such file")
    try:
        with warnings.catch_warnings():  # torch warns about a foreign file's pickle protocol; the refusal says enough
            warnings.simplefilter("ignore")
            doc = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as err:
        # torch's message advises weights_only=False, which runs the file's code: never that.
        raise ModelError(f"checkpoint {path}: not a saeda checkpoint (no torch file of tensors and plain values only); nothing in it was loaded or run") from err
    except Exception as e:  # torch raises several types for a damaged or foreign file
        raise ModelError(f"checkpoint {path}: not a saeda checkpoint ({type(e).__name__}: {_one_line(e)})") from e
    return doc


def check_fields(doc: Any) -> None:
    """The format, and each field of the type it must have."""
    if not isinstance(doc, dict):
        raise ModelError(f"holds a {type(doc).__name__}, not the dict of a saeda checkpoint")
    if doc.get("format") != CHECKPOINT_FORMAT:
        raise ModelError(f"format {reprlib.repr(doc.get('format'))}: expected {CHECKPOINT_FORMAT!r}")
    for key, (kind, what) in CHECKPOINT_FIELDS.items():
        if not isinstance(doc.get(key, OPTIONAL_FIELDS.get(key)), kind):
            raise ModelError(f"{key}: {reprlib.repr(doc.get(key))}, expected {what}")


def check_device(name: str) -> None:
    """A device this machine has (the nets are built on it), and not 'meta' (no data)."""
    try:
        device = torch.device(name)
        torch.empty(0, device=device)  # nothing allocated; raises where the device is missing
    except (RuntimeError, AssertionError) as err:  # torch asserts on a CUDA device it was built without
        raise ModelError(f"config.device: {name!r} is not a torch device of this machine (e.g. 'cpu')") from err
    if device.type == "meta":
        raise ModelError("config.device: 'meta' holds no data; use 'cpu' or a GPU")


def check_weights(weights: dict[Any, Any], built: dict[str, torch.Tensor]) -> None:
    """The weights are exactly the tensors of the nets: names, shapes and dtypes, dense on the CPU."""
    missing, unknown = sorted(set(built) - set(weights)), sorted(map(str, set(weights) - set(built)))
    if missing:
        raise ModelError(f"weights: {len(missing)} tensor(s) of the nets missing, e.g. {missing[0]!r}")
    if unknown:
        raise ModelError(f"weights: {len(unknown)} tensor(s) the nets do not have, e.g. {unknown[0]!r}")
    for key, like in built.items():
        w = weights[key]
        if not isinstance(w, torch.Tensor) or w.layout != torch.strided or w.device.type != "cpu":
            raise ModelError(f"weights[{key!r}]: {reprlib.repr(w)}, expected a dense tensor on the CPU")
        if (w.shape, w.dtype) != (like.shape, like.dtype):
            raise ModelError(f"weights[{key!r}]: {w.dtype} of shape {tuple(w.shape)}, the settings build {like.dtype} of shape {tuple(like.shape)}")


def _one_line(e: BaseException, limit: int = 200) -> str:
    """An exception's message on one line, cut short (torch's run to paragraphs)."""
    text = " ".join(str(e).split()) or "no message"
    return text if len(text) <= limit else text[: limit - 3] + "..."
