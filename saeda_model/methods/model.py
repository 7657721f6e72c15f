"""What every trained model shares, whatever data it is fitted on.

A `Model` holds typed settings (`settings_type`, see settings.py), its networks in
`nets`, what fitting learned besides the weights (`Fitted`: per-domain shapes and
input scalers, the label encoding), the `history` of per-stage losses, and how raw
data became its inputs (`inputs`). It saves checkpoints that load with
`torch.load(..., weights_only=True)` and rebuilds from them. Two kinds build on it:
`Method` (methods/base.py: fitted on a source and a target domain, predicts the
target alone) and `Fusion` (fitted on both sensors' paired windows, predicts from
both). A subclass writes `_build`: create the nets in `self.nets` from `self.fitted_`.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from saeda_model.distributed import spread
from saeda_model.methods.checkpoint import CHECKPOINT_FORMAT, check_device, check_fields, check_weights, read_checkpoint
from saeda_model.methods.checks import Images, ModelError, as_dict, check_images, finite, image_shape
from saeda_model.methods.label_encoding import LabelEncoding
from saeda_model.methods.registry import UnknownMethod, class_names, registered_class
from saeda_model.methods.settings import MethodSettings
from saeda_model.nets import Encoder, NetConfig, make_head
from saeda_model.rows import ScaledRows
from saeda_model.scaling import Scaler
from saeda_model.training import Progress, TrainConfig, batched, train


@dataclass
class Fitted:
    """What fit learned besides the weights: shapes and scalers per domain, labels."""

    shapes: dict[str, tuple[int, int, int]]  # domain name -> (C, H, W)
    scalers: dict[str, Scaler]
    encoding: LabelEncoding
    extra: dict[str, Any] = field(default_factory=dict)  # method-specific, JSON-able

    def to_dict(self) -> dict[str, Any]:
        return {
            "shapes": {k: list(v) for k, v in self.shapes.items()},
            "scalers": {k: s.to_dict() for k, s in self.scalers.items()},
            "targets": self.encoding.to_dict(),  # the key on disk
            "extra": self.extra,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Fitted:
        """What `to_dict` wrote; ModelError names the field (fitted.*) of a damaged one."""
        d = as_dict(d, "fitted")
        shapes = {k: image_shape(v, f"fitted.shapes.{k}") for k, v in as_dict(d.get("shapes"), "fitted.shapes").items()}
        scalers = as_dict(d.get("scalers"), "fitted.scalers")
        if set(scalers) != set(shapes):
            raise ModelError(f"fitted.scalers: for domains {sorted(scalers)}, fitted.shapes has {sorted(shapes)}")
        return cls(
            shapes,
            {k: _scaler(scalers[k], shapes[k][0], f"fitted.scalers.{k}") for k in shapes},
            LabelEncoding.from_dict(d.get("targets")),
            dict(as_dict(d.get("extra", {}), "fitted.extra")),
        )


def _scaler(value: Any, channels: int, field: str) -> Scaler:
    value = as_dict(value, field)
    return Scaler(finite(value.get("low"), f"{field}.low", channels), finite(value.get("high"), f"{field}.high", channels))


@contextlib.contextmanager
def threads(n: int) -> Iterator[None]:
    """Run torch on n intra-op threads, then restore. These nets are small, so one thread
    is the default: more threads mostly add synchronisation (docs/decisions.md, D-04)."""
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


class Model:
    """Settings, nets, fitted state and checkpoints; see the module docstring."""

    settings_type: ClassVar[type[MethodSettings]] = MethodSettings
    domains: ClassVar[tuple[str, ...]] = ()  # the domains `Fitted` holds shapes and scalers of
    # What the model can do, read by runs and sweeps (never its name):
    fuses_sensors: ClassVar[bool] = False  # fit and predict take both sensors' paired windows: no source -> target
    trains_on_target_only: ClassVar[bool] = False  # no source window is used, so source and target may be one sensor
    trains_on_source_only: ClassVar[bool] = False  # no target label is used: a low target score is the expected one

    def __init__(self, *, progress: Progress | None = None, **settings: Any) -> None:
        """Keywords are the settings (see `settings_type`); `progress` is told each epoch's losses."""
        self.settings = self.settings_type.build(type(self).__name__, settings)
        self.progress = progress
        self.device = torch.device(self.settings.device)
        self.history: dict[str, Any] = {}
        self.nets = nn.ModuleDict()
        self.fitted_: Fitted | None = None
        # How raw data became this model's images (a run sets its WindowTransform's
        # dict here); JSON-able, kept in the checkpoint so it rebuilds the input path.
        self.inputs: dict[str, Any] | None = None

    @property
    def problem(self) -> str:
        """The problem: "classification" or "regression" (the `task` setting)."""
        return self.settings.task

    @property
    def fitted(self) -> Fitted:
        if self.fitted_ is None:
            raise ModelError(f"{type(self).__name__} is not fitted: call fit(...) or load a checkpoint first")
        return self.fitted_

    def train_config(self, lr: float | None = None, **overrides: Any) -> TrainConfig:
        return self.settings.loop(lr, **overrides)

    def net_config(self, domain: str) -> NetConfig:
        s = self.settings
        return NetConfig(in_shape=self.fitted.shapes[domain], bottleneck=s.bottleneck, bottleneck_activation=s.bottleneck_activation)

    def new_encoder(self, domain: str) -> Encoder:
        return Encoder(self.net_config(domain)).to(self.device)

    def new_head(self, inputs: int | None = None) -> nn.Module:
        """A head on `inputs` features (default: one bottleneck) with an output per class, or one."""
        return make_head(inputs or self.settings.bottleneck, self.fitted.encoding.n_outputs).to(self.device)

    def scale(self, domain: str, X: Images) -> ScaledRows:
        """Images of `domain` scaled with its training statistics when read (float32 tensors
        a minibatch at a time: `rows.ScaledRows`)."""
        X = check_images(X, f"X_{domain}")
        want = self.fitted.shapes[domain]
        if tuple(X.shape[1:]) != tuple(want):
            raise ModelError(f"X_{domain} images are {tuple(X.shape[1:])}: this model was trained on {tuple(want)}")
        return ScaledRows(X, self.fitted.scalers[domain], self.device)

    def _fit_scalers(self, images: dict[str, list[Images]]) -> dict[str, Scaler]:
        """One input scaler per domain, from all of that domain's training images."""
        try:
            return {domain: Scaler.fit(Xs, self.settings.scaling) for domain, Xs in images.items()}
        except ValueError as e:
            raise ModelError(str(e)) from e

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
        `overrides` (TrainConfig fields) replace the settings' loop values;
        `val_tensors` ([x, y]) replace the held-out split for stopping."""
        encoding = self.fitted.encoding

        def loss_fn(batch: tuple[torch.Tensor, ...], training: bool) -> torch.Tensor:
            return encoding.loss(spread(forward, batch[0]), batch[1])

        cfg = self.train_config(lr, **overrides)
        hist = train(modules, loss_fn, [x, y], cfg, rng, stage=stage, progress=self.progress, val_tensors=val_tensors)
        hist["score"] = self._score(batched(forward, x), y)
        self.history[stage] = hist
        return hist

    def _score(self, outputs: torch.Tensor, y: torch.Tensor) -> float:
        if self.problem == "classification":
            return float((outputs.argmax(dim=1) == y).double().mean())
        resid = F.mse_loss(outputs, y, reduction="sum")
        total = ((y - y.mean()) ** 2).sum().clamp_min(1e-12)
        return float(1.0 - resid / total)

    def _build(self) -> None:
        """Create the networks in `self.nets` from `self.fitted_` (shapes, outputs)."""
        raise NotImplementedError

    def _train_new_nets(self, fit: Callable[[np.random.Generator], object]) -> None:
        """Build fresh nets and train them with `fit(rng)`, seeded: same seed, same data,
        same machine -> same weights."""
        self.history = {}
        with seeded(self.settings.seed, self.settings.n_threads) as rng:
            self._build()
            fit(rng)

    def _infer(self, forward: Callable[[torch.Tensor], torch.Tensor], x: torch.Tensor | ScaledRows) -> torch.Tensor:
        """forward(x) in eval mode, a block of rows at a time, without gradients."""
        with torch.no_grad(), threads(self.settings.n_threads):
            self.nets.eval()
            return batched(forward, x)

    # ---- checkpoints -----------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """A checkpoint of plain tensors and JSON-able values (weights_only=True safe)."""
        doc = {
            "format": CHECKPOINT_FORMAT,
            "method": type(self).__name__,
            "config": self.settings.to_dict(),
            "fitted": self.fitted.to_dict(),
            "history": self.history,
            "inputs": self.inputs,
        }
        try:
            json.dumps(doc)
        except TypeError as e:
            raise ModelError(f"checkpoint of {type(self).__name__}: labels must be JSON-able ({e})") from e
        doc["weights"] = {k: v.detach().cpu().clone() for k, v in self.nets.state_dict().items()}
        return doc

    def save(self, path: str | Path) -> None:
        torch.save(self.state_dict(), Path(path))

    @classmethod
    def from_checkpoint(cls, source: str | Path | dict[str, Any], *, progress: Progress | None = None) -> Model:
        """Rebuild a fitted model from `state_dict()` or a file written by `save`.

        It picks the class named in the checkpoint from the registry (methods/registry.py),
        which must be `cls` or a subclass. A damaged or crafted
        checkpoint is a ModelError naming its field; every field is checked, and the
        weights against the nets the settings describe, before any net is built."""
        where = "checkpoint" if isinstance(source, dict) else f"checkpoint {source}"
        doc = source if isinstance(source, dict) else read_checkpoint(Path(source))
        try:
            check_fields(doc)
            model = _unfitted(_registered_model(cls, doc["method"]), doc["config"], progress)
            model.fitted_ = _fitted_for(model, doc["fitted"])
            check_weights(doc["weights"], _built_tensors(model))
        except ModelError as e:
            raise ModelError(f"{where}: {e}") from e
        model.history, model.inputs = doc.get("history", {}), doc.get("inputs")
        with seeded(model.settings.seed):
            model._build()
        model.nets.load_state_dict(doc["weights"])
        return model


def _unfitted(klass: type[Model], config: dict[str, Any], progress: Progress | None) -> Model:
    """The model with the checkpoint's settings, each checked by its settings type."""
    try:
        model = klass(**config, progress=progress)
    except ModelError as e:  # the settings name themselves; say where they were
        raise ModelError(f"config.{e}") from e
    check_device(model.settings.device)
    return model


def _fitted_for(model: Model, doc: Any) -> Fitted:
    fitted = Fitted.from_dict(doc)
    missing = [d for d in model.domains if d not in fitted.shapes]
    if missing:
        raise ModelError(f"fitted.shapes: no {', '.join(missing)} domain, which {type(model).__name__} needs")
    return fitted


def _built_tensors(model: Model) -> dict[str, torch.Tensor]:
    """The parameters and buffers of the nets `model` builds, laid out on the meta device:
    shapes and dtypes, with nothing allocated, however large the sizes it is asked for."""
    probe = type(model)(**(model.settings.to_dict() | {"device": "meta"}))
    probe.fitted_ = model.fitted_
    with torch.device("meta"):
        probe._build()
    return dict(probe.nets.state_dict())


def _registered_model(cls: type[Model], name: str) -> type[Model]:
    """The registered class called `name` (a checkpoint's "method"); the error says whether
    it is another kind of model or unknown."""
    known = class_names()
    if name not in known:
        raise ModelError(f"it is for method {name!r}, which is no saeda method (known: {', '.join(sorted(known))})")
    try:
        found = registered_class(known[name])
    except UnknownMethod as e:
        raise ModelError(f"it is for method {e}") from e
    if not issubclass(found, cls):
        raise ModelError(
            f"it is for method {name!r}, which is no {cls.__name__}: load it with {name}.from_checkpoint or Model.from_checkpoint"
        )
    return found
