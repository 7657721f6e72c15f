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
import zipfile
from pathlib import Path
from typing import Any

import torch

from saeda_model.methods.checks import ModelError

CHECKPOINT_FORMAT = "saeda-model-checkpoint/1"
# What a checkpoint holds besides "format": field -> (types, what a message calls it).
CHECKPOINT_FIELDS: dict[str, tuple[type | tuple[type, ...], str]] = {
    "method": (str, "a method name"),
    "config": (dict, "a dict of settings"),
    "fitted": (dict, "a dict"),
    "weights": (dict, "a dict of tensors"),
    "history": (dict, "a dict"),
    "inputs": ((dict, type(None)), "a dict or null"),
}
OPTIONAL_FIELDS: dict[str, Any] = {"history": {}, "inputs": None}  # older checkpoints lack them
# The pickle of a checkpoint (settings, history, transform; the tensors are records beside
# it) is read whole by torch.load: a few hundred KB for a long history.
MAX_PICKLE_BYTES = 16 << 20


def read_checkpoint(path: Path) -> Any:
    """The document in `path` (unchecked: see `check_fields`), loaded with weights_only=True once its zip records pass
    (`check_records`); its tensors are memory-mapped from the file, so one the nets do not
    have is never read (`check_weights` refuses it)."""
    if not path.is_file():
        raise ModelError(f"checkpoint {path}: no such file")
    check_records(path)
    try:
        with warnings.catch_warnings():  # torch warns about a foreign file's pickle protocol; the refusal says enough
            warnings.simplefilter("ignore")
            doc = torch.load(path, map_location="cpu", weights_only=True, mmap=True)
    except pickle.UnpicklingError as err:
        # torch's message advises weights_only=False, which runs the file's code: never that.
        raise ModelError(
            f"checkpoint {path}: not a saeda checkpoint (no torch file of tensors and plain values only); nothing in it was loaded or run"
        ) from err
    except Exception as e:  # torch raises several types for a damaged or foreign file
        raise ModelError(f"checkpoint {path}: not a saeda checkpoint ({type(e).__name__}: {_one_line(e)})") from e
    return doc


def check_records(path: Path) -> None:
    """torch.save's zip as torch writes it: every record stored, none compressed (torch.load
    inflates a record before anything is checked: 1.86 MB re-zipped around a 1 GiB tensor
    took `evaluate` to 1.46 GB), and a pickle within MAX_PICKLE_BYTES."""
    try:
        with zipfile.ZipFile(path) as zf:
            records = zf.infolist()
    except (zipfile.BadZipFile, OSError) as err:
        raise ModelError(f"checkpoint {path}: not a saeda checkpoint (not the zip file torch.save writes: {err})") from err
    for record in records:
        if record.compress_type != zipfile.ZIP_STORED or record.compress_size != record.file_size:
            raise ModelError(
                f"checkpoint {path}: record {record.filename!r} is compressed ({record.compress_size} bytes inflating to "
                f"{record.file_size}); torch.save stores its records as they are, so it is refused unread"
            )
        if record.filename.rpartition("/")[2] == "data.pkl" and record.file_size > MAX_PICKLE_BYTES:
            raise ModelError(
                f"checkpoint {path}: record {record.filename!r} is {record.file_size} bytes, over the "
                f"{MAX_PICKLE_BYTES >> 20} MiB a checkpoint's settings and history take; refused unread"
            )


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
            raise ModelError(
                f"weights[{key!r}]: {w.dtype} of shape {tuple(w.shape)}, the settings build {like.dtype} of shape {tuple(like.shape)}"
            )


def _one_line(e: BaseException, limit: int = 200) -> str:
    """An exception's message on one line, cut short (torch's run to paragraphs)."""
    text = " ".join(str(e).split()) or "no message"
    return text if len(text) <= limit else text[: limit - 3] + "..."
