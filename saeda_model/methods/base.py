"""The common method API: every method (SAEDA, the references, the baselines) is one.

A method is scikit-learn shaped: `fit(X_source, y_source, X_target_labelled,
y_target_labelled, X_target_unlabelled=None, *, X_source_paired=None)` returns the
method (`X_source_paired[i]` is the source sensor's view of the same moment as
`X_target_unlabelled[i]`: the rig's pairs; methods that cannot use pairs ignore them), `predict(X_target)`
gives labels of the kind given (or floats), `embed_target(X_target)` gives the
(N, bottleneck) features. Images are numpy (N, C, H, W), any C and H, W >= 4, and
the two domains may differ in C, H and W; a memory-mapped array or a `Rows` selection
of one is read a minibatch at a time, never whole (decoded windows beyond RAM train).

This module holds what they all share: label handling (`Targets`), input scaling with
training statistics, seeding, the minibatch settings, the `history` of per-stage
losses, and checkpoints that load with `torch.load(..., weights_only=True)` (plain
tensors and JSON-able values, no pickled objects). A subclass writes `_build`
(create its networks in `self.nets` from `self.fitted_`), `_fit` (train them),
`_target_outputs` and `_embed_target`.
"""

from __future__ import annotations

import contextlib
import inspect
import json
import pickle
import reprlib
import sys
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Self

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from saeda_collect.errors import SaedaError
from saeda_model.distributed import spread
from saeda_model.nets import BOTTLENECK_ACTIVATIONS, Encoder, NetConfig, make_head
from saeda_model.rows import Rows, ScaledRows
from saeda_model.scaling import Scaler
from saeda_model.training import Progress, TrainConfig, batched, train

CHECKPOINT_FORMAT = "saeda-model-checkpoint/1"
# Bounds on the settings a checkpoint is loaded with: a crafted bottleneck of 2e8 units
# asked for 153.6 GB, and n_threads=10**6 crashed the process (torch.set_num_threads).
MAX_BOTTLENECK = 1 << 16
MAX_THREADS = 256
SETTING_LIMITS = {"bottleneck": (1, MAX_BOTTLENECK), "n_threads": (1, MAX_THREADS)}
Images = np.ndarray | Rows  # (N, C, H, W): in memory, memory-mapped, or rows of either


class ModelError(SaedaError, ValueError):
    """Training data, a setting or a checkpoint is unusable by a model."""


TASKS = ("classification", "regression")


# Regression targets with more distinct values than this are continuous: the class-wise
# terms (SAEDA's matching and MMD) then group them into this many equal-count bins.
MAX_GROUPS = 16


@dataclass(frozen=True)
class Targets:
    """Fitted encoding of one task's labels."""

    task: str
    levels: tuple[Any, ...]  # classes, or the regression groups: unique values, or bin medians
    mean: float = 0.0
    std: float = 1.0
    edges: tuple[float, ...] = ()  # continuous regression: inner edges of the group bins

    @classmethod
    def fit(cls, task: str, *ys: np.ndarray) -> Targets:
        if task not in TASKS:
            raise ModelError(f"task {task!r}: use one of {', '.join(TASKS)}")
        y = np.concatenate([np.asarray(v).ravel() for v in ys])
        try:
            levels = np.unique(y)
        except TypeError as e:
            raise ModelError(f"labels {y[:5].tolist()}...: labels must be of one sortable kind ({e})") from e
        if task == "classification":
            return cls(task, tuple(levels.tolist()))
        y = _as_float(y)
        std, values = float(y.std()) or 1.0, np.unique(y)
        if len(values) <= MAX_GROUPS:  # discrete targets (the sandpaper grits): a group per value
            return cls(task, tuple(values.tolist()), float(y.mean()), std)
        edges = np.unique(np.quantile(y, np.arange(1, MAX_GROUPS) / MAX_GROUPS))
        bins = np.digitize(y, edges)
        medians = tuple(float(np.median(y[bins == b])) for b in range(len(edges) + 1))
        return cls(task, medians, float(y.mean()), std, tuple(edges.tolist()))

    @property
    def n_outputs(self) -> int:
        return len(self.levels) if self.task == "classification" else 1

    def encode(self, y: np.ndarray) -> torch.Tensor:
        """Class codes (int64) or standardised targets (float32, shape (N, 1))."""
        if self.task == "classification":
            return torch.from_numpy(self._codes(np.asarray(y).ravel()))
        y = (_as_float(y) - self.mean) / self.std
        return torch.from_numpy(y.astype(np.float32).reshape(-1, 1))

    def groups(self, y: np.ndarray) -> torch.Tensor:
        """Integer group ids for class-wise alignment: class codes, unique-value index, or
        (continuous regression targets) the bin of each value."""
        y = np.asarray(y).ravel()
        if self.edges:
            return torch.from_numpy(np.digitize(_as_float(y), np.asarray(self.edges)).astype(np.int64))
        return torch.from_numpy(self._codes(y if self.task == "classification" else _as_float(y)))

    def loss(self, outputs: torch.Tensor, encoded: torch.Tensor) -> torch.Tensor:
        """Categorical cross-entropy on logits, or mean squared error."""
        if self.task == "classification":
            return F.cross_entropy(outputs, encoded)
        return F.mse_loss(outputs, encoded)

    def decode(self, outputs: torch.Tensor) -> np.ndarray:
        """Head outputs -> labels of the kind given to fit, or floats in label units."""
        out = outputs.detach().cpu()
        if self.task == "classification":
            return np.asarray(self.levels)[out.argmax(dim=1).numpy()]
        return out[:, 0].double().numpy() * self.std + self.mean

    def to_dict(self) -> dict[str, Any]:
        return {"task": self.task, "levels": list(self.levels), "mean": self.mean, "std": self.std, "edges": list(self.edges)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Targets:
        """The encoding `to_dict` wrote; ModelError names the field (fitted.targets.*) of a damaged one."""
        d = _dict(d, "fitted.targets")
        if d.get("task") not in TASKS:
            raise ModelError(f"fitted.targets.task: {reprlib.repr(d.get('task'))}, expected one of {', '.join(TASKS)}")
        levels = d.get("levels")
        if not isinstance(levels, list) or not levels or len({type(v) for v in levels}) != 1 or type(levels[0]) not in (str, int, float, bool):
            raise ModelError(f"fitted.targets.levels: {reprlib.repr(levels)}, expected a list of labels of one kind (strings or numbers)")
        mean, std = _finite([d.get("mean"), d.get("std")], "fitted.targets.mean/std", 2)
        if std <= 0:
            raise ModelError(f"fitted.targets.std: {std}, expected > 0")
        edges = d.get("edges", [])  # absent in checkpoints from before continuous targets
        if not isinstance(edges, list) or len(edges) >= MAX_GROUPS or edges != sorted(_finite(edges, "fitted.targets.edges", len(edges))):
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


@dataclass
class Fitted:
    """What fit learned besides the weights: shapes and scalers per domain, labels."""

    shapes: dict[str, tuple[int, int, int]]  # domain name -> (C, H, W)
    scalers: dict[str, Scaler]
    targets: Targets
    extra: dict[str, Any] = field(default_factory=dict)  # method-specific, JSON-able

    def to_dict(self) -> dict[str, Any]:
        return {
            "shapes": {k: list(v) for k, v in self.shapes.items()},
            "scalers": {k: s.to_dict() for k, s in self.scalers.items()},
            "targets": self.targets.to_dict(),
            "extra": self.extra,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Fitted:
        """What `to_dict` wrote; ModelError names the field (fitted.*) of a damaged one."""
        d = _dict(d, "fitted")
        shapes = {k: _image_shape(v, f"fitted.shapes.{k}") for k, v in _dict(d.get("shapes"), "fitted.shapes").items()}
        scalers = _dict(d.get("scalers"), "fitted.scalers")
        if set(scalers) != set(shapes):
            raise ModelError(f"fitted.scalers: for domains {sorted(scalers)}, fitted.shapes has {sorted(shapes)}")
        return cls(
            shapes,
            {k: _scaler(scalers[k], shapes[k][0], f"fitted.scalers.{k}") for k in shapes},
            Targets.from_dict(d.get("targets")),
            dict(_dict(d.get("extra", {}), "fitted.extra")),
        )


@dataclass
class FitData:
    """Training data: images scaled when read (`ScaledRows`: index them with row
    positions to get float32 tensors); y encoded; g the alignment groups."""

    xs: ScaledRows
    ys: torch.Tensor
    gs: torch.Tensor
    xt: ScaledRows
    yt: torch.Tensor
    gt: torch.Tensor
    xu: ScaledRows | None = None  # unlabelled target windows, if given
    xsp: ScaledRows | None = None  # the source's view of the same moments as xu, if given
    # Labelled target windows of held-out SESSIONS (the dataset's val split), for stopping:
    # windows of one session overlap in time, so a random share of the training rows is
    # a leaky held-out set (docs/decisions.md).
    xv: ScaledRows | None = None
    yv: torch.Tensor | None = None


@contextlib.contextmanager
def threads(n: int) -> Iterator[None]:
    """Run torch on n intra-op threads, then restore. These nets are small, so one thread
    is the default: more threads mostly add synchronisation (docs/decisions.md)."""
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


@contextlib.contextmanager
def seeded(seed: int, n_threads: int = 1) -> Iterator[np.random.Generator]:
    """Seed torch (without touching the caller's global RNG state) and yield a numpy
    Generator for data order: same seed, same data, same machine -> same weights."""
    was_deterministic = torch.are_deterministic_algorithms_enabled()
    with torch.random.fork_rng(devices=[]), threads(n_threads):
        torch.manual_seed(seed)
        torch.use_deterministic_algorithms(True, warn_only=True)
        try:
            yield np.random.default_rng(seed)
        finally:
            torch.use_deterministic_algorithms(was_deterministic)


def check_images(X: Images, name: str) -> Images:
    """X as a numpy (N, C, H, W) array (or `Rows`, left unread) with N >= 1 and H, W >= 4, else ModelError."""
    X = X if isinstance(X, Rows) else np.asarray(X)
    if X.ndim != 4 or X.shape[0] < 1 or X.shape[2] < 4 or X.shape[3] < 4:
        raise ModelError(f"{name} has shape {X.shape}: expected (N, C, H, W) with N >= 1 and H, W >= 4")
    if not np.issubdtype(X.dtype, np.number):
        raise ModelError(f"{name} has dtype {X.dtype}: expected numbers")
    return X


def _same_shape(X: np.ndarray, like: np.ndarray, like_name: str) -> np.ndarray:
    if X.shape[1:] != like.shape[1:]:
        raise ModelError(f"{like_name} images are {like.shape[1:]} but these are {X.shape[1:]}: same sensor, same shape")
    return X


def _joined(X: Images, more: Images | None) -> list[Images]:
    """The images a domain's scaler is fitted on: labelled and unlabelled alike."""
    return [X] if more is None else [X, more]


def check_pair(X: np.ndarray, y: np.ndarray, name: str) -> tuple[np.ndarray, np.ndarray]:
    X, y = check_images(X, f"X_{name}"), np.asarray(y).ravel()
    if len(y) != len(X):
        raise ModelError(f"y_{name} has {len(y)} labels for {len(X)} images in X_{name}: give one label per image")
    return X, y


class Method:
    """Base of every method; see the module docstring for the contract."""

    # Domain names used for shapes and scalers; Fusion uses its own.
    domains: ClassVar[tuple[str, ...]] = ("source", "target")

    def __init__(
        self,
        *,
        task: str = "classification",
        bottleneck: int = 100,
        bottleneck_activation: str = "relu",
        seed: int = 0,
        lr: float = 1e-3,
        batch_size: int = 32,
        max_epochs: int = 200,
        patience: int = 15,
        min_delta: float = 1e-4,
        val_fraction: float = 0.15,
        # "quantile" (1st-99th percentile per channel): radar windows carry rare bright
        # bins that, with "minmax", squeeze the rest into a sliver of [0, 1] (docs/decisions.md).
        scaling: str = "quantile",
        device: str = "cpu",
        n_threads: int = 1,
        progress: Progress | None = None,
    ) -> None:
        if task not in TASKS:
            raise ModelError(f"task {task!r}: use one of {', '.join(TASKS)}")
        if bottleneck < 1:
            raise ModelError(f"bottleneck={bottleneck}: must be >= 1")
        if bottleneck_activation not in BOTTLENECK_ACTIVATIONS:
            raise ModelError(f"bottleneck_activation={bottleneck_activation!r}: use one of {', '.join(BOTTLENECK_ACTIVATIONS)}")
        self.config: dict[str, Any] = dict(
            task=task, bottleneck=bottleneck, bottleneck_activation=bottleneck_activation, seed=seed, lr=lr, batch_size=batch_size, max_epochs=max_epochs,
            patience=patience, min_delta=min_delta, val_fraction=val_fraction, scaling=scaling, device=device, n_threads=n_threads,
        )  # fmt: skip
        self.train_config(lr)  # validate the loop settings now, not mid-fit
        self.progress = progress
        self.device = torch.device(device)
        self.history: dict[str, Any] = {}
        self.nets = nn.ModuleDict()
        self.fitted_: Fitted | None = None
        # How raw data became this model's images (a run sets its WindowTransform's
        # dict here); JSON-able, kept in the checkpoint so it rebuilds the input path.
        self.inputs: dict[str, Any] | None = None

    def _add_config(self, **extra: Any) -> None:
        """Subclasses record their own JSON-able settings (restored by from_checkpoint)."""
        json.dumps(extra)
        self.config.update(extra)

    @property
    def task(self) -> str:
        return self.config["task"]

    @property
    def seed(self) -> int:
        return self.config["seed"]

    def train_config(self, lr: float | None = None, **overrides: Any) -> TrainConfig:
        """The loop settings from the constructor, with a stage's own lr or overrides."""
        c = self.config
        keys = ("batch_size", "max_epochs", "patience", "min_delta", "val_fraction")
        args = {k: c[k] for k in keys} | {"lr": c["lr"] if lr is None else lr} | overrides
        try:
            return TrainConfig(**args)
        except ValueError as e:
            raise ModelError(str(e)) from e

    # ---- fit / predict -------------------------------------------------------------

    def fit(
        self,
        X_source: np.ndarray,
        y_source: np.ndarray,
        X_target_labelled: np.ndarray,
        y_target_labelled: np.ndarray,
        X_target_unlabelled: np.ndarray | None = None,
        *,
        X_source_paired: np.ndarray | None = None,
        validation: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> Self:
        """Train on labelled source, labelled target and optional unlabelled target
        windows; `X_source_paired[i]`, if given, is the source's view of the moment of
        `X_target_unlabelled[i]`. `validation` = (X, y): labelled target windows of
        sessions not in the training data, used (where a method supports it) to decide
        when to stop instead of a random share of the training rows."""
        data = self._prepare(X_source, y_source, X_target_labelled, y_target_labelled, X_target_unlabelled, X_source_paired, validation)
        self.history = {}
        with seeded(self.seed, self.config["n_threads"]) as rng:
            self._build()
            self._fit(data, rng)
        return self

    def predict(self, X_target: np.ndarray) -> np.ndarray:
        """Labels (the kind given to fit) or floats for target windows (N, C, H, W)."""
        x = self.scale("target", X_target)
        with torch.no_grad(), threads(self.config["n_threads"]):
            self.nets.eval()
            return self.fitted.targets.decode(batched(self._target_outputs, x))

    def embed_target(self, X_target: np.ndarray) -> np.ndarray:
        """Bottleneck features (N, bottleneck) of target windows."""
        x = self.scale("target", X_target)
        with torch.no_grad(), threads(self.config["n_threads"]):
            self.nets.eval()
            return batched(self._embed_target, x).cpu().numpy()

    # ---- what subclasses write -------------------------------------------------------

    def _build(self) -> None:
        """Create the networks in `self.nets` from `self.fitted_` (shapes, outputs)."""
        raise NotImplementedError

    def _fit(self, data: FitData, rng: np.random.Generator) -> None:
        raise NotImplementedError

    def _target_outputs(self, x: torch.Tensor) -> torch.Tensor:
        """Head outputs (logits or standardised values) for scaled target images."""
        raise NotImplementedError

    def _embed_target(self, x: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    # ---- shared helpers --------------------------------------------------------------

    @property
    def fitted(self) -> Fitted:
        if self.fitted_ is None:
            raise ModelError(f"{type(self).__name__} is not fitted: call fit(...) or load a checkpoint first")
        return self.fitted_

    def net_config(self, domain: str) -> NetConfig:
        c = self.config
        return NetConfig(in_shape=self.fitted.shapes[domain], bottleneck=c["bottleneck"], bottleneck_activation=c["bottleneck_activation"])

    def new_encoder(self, domain: str) -> Encoder:
        return Encoder(self.net_config(domain)).to(self.device)

    def new_head(self) -> nn.Module:
        return make_head(self.config["bottleneck"], self.fitted.targets.n_outputs).to(self.device)

    def scale(self, domain: str, X: Images) -> ScaledRows:
        """Images of `domain` scaled with its training statistics when read (float32 tensors
        a minibatch at a time: `rows.ScaledRows`)."""
        X = check_images(X, f"X_{domain}")
        want = self.fitted.shapes[domain]
        if tuple(X.shape[1:]) != tuple(want):
            raise ModelError(f"X_{domain} images are {tuple(X.shape[1:])}: this model was trained on {tuple(want)}")
        return ScaledRows(X, self.fitted.scalers[domain], self.device)

    def _prepare(self, Xs, ys, Xt, yt, Xu, Xsp=None, validation=None) -> FitData:
        Xs, ys = check_pair(Xs, ys, "source")
        Xt, yt = check_pair(Xt, yt, "target_labelled")
        Xu = None if Xu is None else _same_shape(check_images(Xu, "X_target_unlabelled"), Xt, "X_target_labelled")
        Xsp = None if Xsp is None else _same_shape(check_images(Xsp, "X_source_paired"), Xs, "X_source")
        if Xsp is not None and (Xu is None or len(Xu) != len(Xsp)):
            n_u = 0 if Xu is None else len(Xu)
            raise ModelError(f"X_source_paired has {len(Xsp)} windows, X_target_unlabelled {n_u}: give one source view per unlabelled target window")
        targets = Targets.fit(self.task, ys, yt)
        if validation is not None:
            Xv, yv = check_pair(*validation, "validation")
            _same_shape(Xv, Xt, "X_target_labelled")
            yv_encoded = targets.encode(yv)  # a class never seen in training is refused here, by name
        method = self.config["scaling"]
        try:
            scalers = {"source": Scaler.fit(_joined(Xs, Xsp), method), "target": Scaler.fit(_joined(Xt, Xu), method)}
        except ValueError as e:
            raise ModelError(str(e)) from e
        self.fitted_ = Fitted({"source": tuple(Xs.shape[1:]), "target": tuple(Xt.shape[1:])}, scalers, targets)
        return FitData(
            self.scale("source", Xs), targets.encode(ys).to(self.device), targets.groups(ys).to(self.device),
            self.scale("target", Xt), targets.encode(yt).to(self.device), targets.groups(yt).to(self.device),
            None if Xu is None else self.scale("target", Xu), None if Xsp is None else self.scale("source", Xsp),
            None if validation is None else self.scale("target", Xv), None if validation is None else yv_encoded.to(self.device),
        )  # fmt: skip

    def fit_supervised(
        self,
        modules: list[nn.Module],
        forward: Callable[[torch.Tensor], torch.Tensor],
        x: torch.Tensor | ScaledRows,
        y: torch.Tensor,
        rng: np.random.Generator,
        *,
        stage: str,
        lr: float | None = None,
        val_tensors: list[torch.Tensor | ScaledRows] | None = None,
        **overrides: Any,
    ) -> dict[str, Any]:
        """Train `modules` so that forward(x) predicts y (cross-entropy or MSE); records
        the loss curve under history[stage] and the training-set score as
        history[stage]["score"] (accuracy, or R^2 for regression). `lr` and
        `overrides` (TrainConfig fields) replace the constructor's settings;
        `val_tensors` ([x, y]) replace the held-out split for stopping."""
        targets = self.fitted.targets

        def loss_fn(batch: tuple[torch.Tensor, ...], training: bool) -> torch.Tensor:
            return targets.loss(spread(forward, batch[0]), batch[1])

        cfg = self.train_config(lr, **overrides)
        hist = train(modules, loss_fn, [x, y], cfg, rng, stage=stage, progress=self.progress, val_tensors=val_tensors)
        hist["score"] = self._score(batched(forward, x), y)
        self.history[stage] = hist
        return hist

    def _score(self, outputs: torch.Tensor, y: torch.Tensor) -> float:
        if self.task == "classification":
            return float((outputs.argmax(dim=1) == y).double().mean())
        resid = F.mse_loss(outputs, y, reduction="sum")
        total = ((y - y.mean()) ** 2).sum().clamp_min(1e-12)
        return float(1.0 - resid / total)

    # ---- checkpoints -----------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """A checkpoint of plain tensors and JSON-able values (weights_only=True safe)."""
        doc = {
            "format": CHECKPOINT_FORMAT,
            "method": type(self).__name__,
            "config": dict(self.config),
            "fitted": self.fitted.to_dict(),
            "history": self.history,
            "inputs": self.inputs,
        }
        try:
            json.dumps(doc)
        except TypeError as e:
            raise ModelError(f"checkpoint of {type(self).__name__}: labels and settings must be JSON-able ({e})") from e
        doc["weights"] = {k: v.detach().cpu().clone() for k, v in self.nets.state_dict().items()}
        return doc

    def save(self, path: str | Path) -> None:
        torch.save(self.state_dict(), Path(path))

    @classmethod
    def from_checkpoint(cls, source: str | Path | dict[str, Any], *, progress: Progress | None = None) -> Method:
        """Rebuild a fitted method from `state_dict()` or a file written by `save`.

        Called on `Method`, it picks the subclass named in the checkpoint. A damaged or
        crafted checkpoint is a ModelError naming its field; every field is checked, and
        the weights against the nets the settings describe, before any net is built."""
        where = "checkpoint" if isinstance(source, dict) else f"checkpoint {source}"
        doc = source if isinstance(source, dict) else _load(Path(source))
        try:
            model = _unfitted(cls, doc, progress)
            model.fitted_ = _fitted_for(model, doc["fitted"])
            _check_weights(doc["weights"], _built_tensors(model))
        except ModelError as e:
            raise ModelError(f"{where}: {e}") from e
        model.history, model.inputs = doc.get("history", {}), doc.get("inputs")
        with seeded(model.seed):
            model._build()
        model.nets.load_state_dict(doc["weights"])
        return model


# What a checkpoint holds besides "format": field -> (types, what a message calls it).
CHECKPOINT_FIELDS: dict[str, tuple[type | tuple[type, ...], str]] = {
    "method": (str, "a method name"), "config": (dict, "a dict of settings"), "fitted": (dict, "a dict"),
    "weights": (dict, "a dict of tensors"), "history": (dict, "a dict"), "inputs": ((dict, type(None)), "a dict or null"),
}  # fmt: skip
OPTIONAL_FIELDS: dict[str, Any] = {"history": {}, "inputs": None}  # older checkpoints lack them


def _load(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise ModelError(f"checkpoint {path}: no such file")
    try:
        with warnings.catch_warnings():  # torch warns about a foreign file's pickle protocol; the refusal says enough
            warnings.simplefilter("ignore")
            return torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as err:
        # torch's message advises weights_only=False, which runs the file's code: never that.
        raise ModelError(f"checkpoint {path}: not a saeda checkpoint (no torch file of tensors and plain values only); nothing in it was loaded or run") from err
    except Exception as e:  # torch raises several types for a damaged or foreign file
        raise ModelError(f"checkpoint {path}: not a saeda checkpoint ({type(e).__name__}: {_one_line(e)})") from e


def _unfitted(cls: type[Method], doc: Any, progress: Progress | None) -> Method:
    """The method the checkpoint names, made with its settings once their types and sizes are checked."""
    if not isinstance(doc, dict):
        raise ModelError(f"holds a {type(doc).__name__}, not the dict of a saeda checkpoint")
    if doc.get("format") != CHECKPOINT_FORMAT:
        raise ModelError(f"format {reprlib.repr(doc.get('format'))}: expected {CHECKPOINT_FORMAT!r}")
    for key, (kind, what) in CHECKPOINT_FIELDS.items():
        if not isinstance(doc.get(key, OPTIONAL_FIELDS.get(key)), kind):
            raise ModelError(f"{key}: {reprlib.repr(doc.get(key))}, expected {what}")
    klass = _find_method(cls, doc["method"])
    _check_settings(klass, doc["config"])
    try:
        return klass(**doc["config"], progress=progress)
    except (TypeError, ValueError) as e:  # the constructors' own checks name the setting
        raise ModelError(f"config: {e}") from e


def _check_settings(klass: type[Method], config: dict[str, Any]) -> None:
    """Each setting is one `klass` takes, of its default's type, and within SETTING_LIMITS."""
    kinds = _setting_kinds(klass)
    for key, value in config.items():
        if key not in kinds:
            raise ModelError(f"config.{key}: not a setting of {klass.__name__}")
        if kinds[key] is not None and not _is_a(value, kinds[key]):
            raise ModelError(f"config.{key}: {reprlib.repr(value)}, expected {kinds[key].__name__}")
        low, high = SETTING_LIMITS.get(key, (value, value))
        if not low <= value <= high:
            raise ModelError(f"config.{key}: {value}, expected {low} to {high}")
    _check_device(config.get("device", "cpu"))


def _check_device(name: str) -> None:
    """A device this machine has (the nets are built on it), and not 'meta' (no data)."""
    try:
        device = torch.device(name)
        torch.empty(0, device=device)  # nothing allocated; raises where the device is missing
    except (RuntimeError, AssertionError) as err:  # torch asserts on a CUDA device it was built without
        raise ModelError(f"config.device: {name!r} is not a torch device of this machine (e.g. 'cpu')") from err
    if device.type == "meta":
        raise ModelError("config.device: 'meta' holds no data; use 'cpu' or a GPU")


def _setting_kinds(klass: type[Method]) -> dict[str, type | None]:
    """Constructor setting -> the type of its default (None: any), over `klass` and the
    bases its **kwargs reach; `progress` is a callback, never a stored setting."""
    kinds: dict[str, type | None] = {}
    for k in reversed([k for k in klass.__mro__ if issubclass(k, Method) and "__init__" in vars(k)]):
        for p in inspect.signature(k.__init__).parameters.values():
            if p.kind is p.KEYWORD_ONLY:
                kinds[p.name] = None if p.default is None or p.default is p.empty else type(p.default)
    kinds.pop("progress", None)
    return kinds


def _is_a(value: Any, kind: type) -> bool:
    """isinstance, except that a bool is no number and an int is a float."""
    if isinstance(value, bool) and kind is not bool:
        return False
    return isinstance(value, (int, float) if kind is float else kind)


def _fitted_for(model: Method, doc: Any) -> Fitted:
    fitted = Fitted.from_dict(doc)
    missing = [d for d in model.domains if d not in fitted.shapes]
    if missing:
        raise ModelError(f"fitted.shapes: no {', '.join(missing)} domain, which {type(model).__name__} needs")
    return fitted


def _built_tensors(model: Method) -> dict[str, torch.Tensor]:
    """The parameters and buffers of the nets `model` builds, laid out on the meta device:
    shapes and dtypes, with nothing allocated, however large the sizes it is asked for."""
    probe = type(model)(**(model.config | {"device": "meta"}))
    probe.fitted_ = model.fitted_
    with torch.device("meta"):
        probe._build()
    return dict(probe.nets.state_dict())


def _check_weights(weights: dict[Any, Any], built: dict[str, torch.Tensor]) -> None:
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


def _find_method(cls: type[Method], name: str) -> type[Method]:
    stack, seen = [cls], []
    while stack:
        k = stack.pop()
        if k.__name__ == name:
            return k
        seen.append(k.__name__)
        stack.extend(k.__subclasses__())
    raise ModelError(f"it is for method {name!r}: import the module that defines it (known: {sorted(seen)})")


def _dict(value: Any, field: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ModelError(f"{field}: {reprlib.repr(value)}, expected a dict")
    return value


def _finite(values: Any, field: str, n: int) -> tuple[float, ...]:
    """`values` as floats: a list of n finite numbers, else ModelError naming the field."""
    # abs(v) <= max float refuses NaN, inf and ints too large for a float alike
    if not (isinstance(values, list) and len(values) == n and all(_is_a(v, float) and abs(v) <= sys.float_info.max for v in values)):
        raise ModelError(f"{field}: {reprlib.repr(values)}, expected {n} finite number(s)")
    return tuple(float(v) for v in values)


def _image_shape(value: Any, field: str) -> tuple[int, int, int]:
    if not (isinstance(value, list) and len(value) == 3 and all(_is_a(v, int) for v in value) and value[0] >= 1 and min(value[1:]) >= 4):
        raise ModelError(f"{field}: {reprlib.repr(value)}, expected [C, H, W] with C >= 1 and H, W >= 4")
    return tuple(value)  # type: ignore[return-value]


def _scaler(value: Any, channels: int, field: str) -> Scaler:
    value = _dict(value, field)
    return Scaler(_finite(value.get("low"), f"{field}.low", channels), _finite(value.get("high"), f"{field}.high", channels))


def _one_line(e: BaseException, limit: int = 200) -> str:
    """An exception's message on one line, cut short (torch's run to paragraphs)."""
    text = " ".join(str(e).split()) or "no message"
    return text if len(text) <= limit else text[: limit - 3] + "..."
