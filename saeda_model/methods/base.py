"""The common method API: every method (SAEDA, the references, the baselines) is one.

A method is scikit-learn shaped: `fit(X_source, y_source, X_target_labelled,
y_target_labelled, X_target_unlabelled=None, *, X_source_paired=None)` returns the
method (`X_source_paired[i]` is the source sensor's view of the same moment as
`X_target_unlabelled[i]`: the rig's pairs; methods that cannot use pairs ignore them), `predict(X_target)`
gives labels of the kind given (or floats), `embed_target(X_target)` gives the
(N, bottleneck) features. Images are numpy (N, C, H, W), any C and H, W >= 4, and
the two domains may differ in C, H and W; a memory-mapped array or a `Rows` selection
of one is read a minibatch at a time, never whole (decoded windows beyond RAM train).

Settings, nets, scaling, seeding, history and checkpoints are every model's
(methods/model.py). A method writes `_build` (create its networks in `self.nets`
from `self.fitted_`), `_fit` (train them), `_target_outputs` and `_embed_target`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Self

import numpy as np
import torch

from saeda_model.methods.checks import Images, ModelError, check_images, check_pair, chw
from saeda_model.methods.label_encoding import LabelEncoding
from saeda_model.methods.model import Fitted, Model
from saeda_model.rows import ScaledRows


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
    # a leaky held-out set (docs/decisions.md, D-01).
    xv: ScaledRows | None = None
    yv: torch.Tensor | None = None


class Method(Model):
    """Base of every source -> target method; see the module docstring."""

    domains: ClassVar[tuple[str, ...]] = ("source", "target")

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
        self._train_new_nets(lambda rng: self._fit(data, rng))
        return self

    def predict(self, X_target: np.ndarray) -> np.ndarray:
        """Labels (the kind given to fit) or floats for target windows (N, C, H, W)."""
        return self.fitted.encoding.decode(self._infer(self._target_outputs, self.scale("target", X_target)))

    def predict_proba(self, X_target: np.ndarray) -> np.ndarray:
        """Class probabilities (N, classes) of target windows, columns in `classes_` order
        (the softmax of the head's logits); classification only."""
        if self.problem != "classification":
            raise ModelError(f"predict_proba: a {self.problem} model predicts values, not class probabilities; use predict")
        logits = self._infer(self._target_outputs, self.scale("target", X_target))
        return torch.softmax(logits.double(), dim=1).cpu().numpy()

    @property
    def classes_(self) -> np.ndarray:
        """The classes seen in fit, in the column order of `predict_proba`."""
        return np.asarray(self.fitted.encoding.levels)

    def embed_target(self, X_target: np.ndarray) -> np.ndarray:
        """Bottleneck features (N, bottleneck) of target windows."""
        return self._infer(self._embed_target, self.scale("target", X_target)).cpu().numpy()

    # ---- what subclasses write -------------------------------------------------------

    def _fit(self, data: FitData, rng: np.random.Generator) -> None:
        raise NotImplementedError

    def _target_outputs(self, x: torch.Tensor) -> torch.Tensor:
        """Head outputs (logits or standardised values) for scaled target images."""
        raise NotImplementedError

    def _embed_target(self, x: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def _prepare(
        self,
        Xs: Images,
        ys: np.ndarray,
        Xt: Images,
        yt: np.ndarray,
        Xu: Images | None,
        Xsp: Images | None = None,
        validation: tuple[Images, np.ndarray] | None = None,
    ) -> FitData:
        Xs, ys = check_pair(Xs, ys, "source")
        Xt, yt = check_pair(Xt, yt, "target_labelled")
        Xu = None if Xu is None else _same_shape(check_images(Xu, "X_target_unlabelled"), Xt, "X_target_labelled")
        Xsp = None if Xsp is None else _same_shape(check_images(Xsp, "X_source_paired"), Xs, "X_source")
        if Xsp is not None and (Xu is None or len(Xu) != len(Xsp)):
            n_u = 0 if Xu is None else len(Xu)
            raise ModelError(
                f"X_source_paired has {len(Xsp)} windows, X_target_unlabelled {n_u}: give one source view per unlabelled target window"
            )
        encoding = LabelEncoding.fit(self.problem, ys, yt)
        if validation is not None:
            Xv, yv = check_pair(validation[0], validation[1], "validation")
            _same_shape(Xv, Xt, "X_target_labelled")
            yv_encoded = encoding.encode(yv)  # a class never seen in training is refused here, by name
        scalers = self._fit_scalers({"source": _joined(Xs, Xsp), "target": _joined(Xt, Xu)})
        self.fitted_ = Fitted({"source": chw(Xs), "target": chw(Xt)}, scalers, encoding)
        return FitData(
            self.scale("source", Xs),
            encoding.encode(ys).to(self.device),
            encoding.groups(ys).to(self.device),
            self.scale("target", Xt),
            encoding.encode(yt).to(self.device),
            encoding.groups(yt).to(self.device),
            None if Xu is None else self.scale("target", Xu),
            None if Xsp is None else self.scale("source", Xsp),
            None if validation is None else self.scale("target", Xv),
            None if validation is None else yv_encoded.to(self.device),
        )


def _same_shape(X: Images, like: Images, like_name: str) -> Images:
    if X.shape[1:] != like.shape[1:]:
        raise ModelError(f"{like_name} images are {like.shape[1:]} but these are {X.shape[1:]}: same sensor, same shape")
    return X


def _joined(X: Images, more: Images | None) -> list[Images]:
    """The images a domain's scaler is fitted on: labelled and unlabelled alike."""
    return [X] if more is None else [X, more]
