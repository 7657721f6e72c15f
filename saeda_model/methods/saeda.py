"""SAEDA: simultaneously learned autoencoders for domain adaptation (paper Algorithm 1).

1. Match the per-class sample counts of source and labelled target by resampling
   the smaller side (seeded), sort both by class, and pair them row by row, so any
   minibatch of pairs holds every one of its classes in both domains.
2. Train both autoencoders in one graph: L = L_s + L_t with L_s = BCE(source recon),
   L_t = BCE(target recon) + beta * MMD of the bottlenecks, class-wise (eq. 4, the
   default) or global (multi-bandwidth Gaussian, as in the public Keras script;
   `mmd="global"`) or centroid (eq. 3, `mmd="linear"`). Adam (default lr 1e-3, not the paper's
   1e-4: see `SAEDASettings`), to convergence of a held-out loss, capped at `max_epochs`.
3. Freeze the source encoder; train the head (softmax classifier or linear
   regression) on the source bottleneck features with the source labels.
4. Put the frozen target encoder under that head; fine-tune the head on the labelled
   target windows; predict target windows with target encoder + head.

Regression groups the targets by their unique values (the sandpaper grits) for the
matching and the class-wise MMD.

Extension (not in the paper): `X_target_unlabelled`, if given, also enters the target
reconstruction term of stage 2 (each training step adds an equal-sized batch of
unlabelled windows); it never enters the MMD, which needs labels.

A known weakness: the class-wise MMD can shrink both ReLU bottlenecks until units die,
and the stage-3 head then fits the source poorly; history["bottleneck_norm"] and
history["head_source"]["score"] show it, and `bottleneck_activation="leaky_relu"` (not the
paper's) keeps the units alive. What was measured, and what did not help, is in
docs/decisions.md, D-04 ("figures moved out of the code").

Held-out rows of stage 2 are pairs; with few target labels their target halves are
resampled copies of training windows, so that loss tracks convergence, not target
generalisation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, cast

import numpy as np
import torch
from torch import nn

from saeda_model.distributed import spread
from saeda_model.losses import bce_reconstruction, classwise_mmd, gaussian_mmd, linear_mmd
from saeda_model.methods.base import FitData, Method
from saeda_model.methods.checks import ModelError
from saeda_model.methods.settings import MethodSettings, above, one_of, within
from saeda_model.nets import AutoEncoder
from saeda_model.rows import ScaledRows
from saeda_model.training import batched, train

MMD_KINDS = ("classwise", "global", "linear")
HEAD_SELECT = ("target", "source")


@dataclass(frozen=True)
class SAEDASettings(MethodSettings):
    """SAEDA's weights, alignment and head stages besides every method's settings."""

    # Defaults that depart from the paper (lr 1e-4, no stated schedule): at 1e-4 the
    # autoencoders do not converge within minutes of a fit (the paper says it tuned
    # lr); min_delta 1e-3 stops at the plateau of a held-out loss of order 1; the heads
    # keep lr 1e-3 (higher fit the source better and transferred worse). Measured
    # figures: docs/decisions.md, D-04 ("figures moved out of the code").
    beta: float = 0.25
    mmd: str = "classwise"
    head_lr: float = 1e-3
    head_max_epochs: int = 500
    finetune_lr: float = 1e-3
    head_select: str = "source"
    max_epochs: int = 60
    patience: int = 10
    min_delta: float = 1e-3

    def check(self) -> None:
        one_of("mmd", self.mmd, MMD_KINDS)
        within("beta", self.beta, 0)
        one_of("head_select", self.head_select, HEAD_SELECT)
        above("head_lr", self.head_lr, 0)
        above("finetune_lr", self.finetune_lr, 0)
        within("head_max_epochs", self.head_max_epochs, 1)
        super().check()


class SAEDA(Method):
    """SAEDA for classification or regression; see the module docstring. Settings: `SAEDASettings`."""

    settings_type = SAEDASettings
    settings: SAEDASettings

    def _build(self) -> None:
        self.nets["ae_source"] = AutoEncoder(self.net_config("source")).to(self.device)
        self.nets["ae_target"] = AutoEncoder(self.net_config("target")).to(self.device)
        self.nets["head"] = nn.Sequential(FeatureNorm(self.settings.bottleneck), self.new_head()).to(self.device)

    def _autoencoder(self, domain: str) -> AutoEncoder:
        return cast(AutoEncoder, self.nets[f"ae_{domain}"])

    def _feature_norm(self) -> FeatureNorm:
        """The head's first layer."""
        return cast(FeatureNorm, cast(nn.Sequential, self.nets["head"])[0])

    def _fit(self, data: FitData, rng: np.random.Generator) -> None:
        self._train_autoencoders(data, rng)
        s, head = self.settings, self.nets["head"]
        enc_s, enc_t = self._autoencoder("source").encoder.eval(), self._autoencoder("target").encoder.eval()
        zs, zt = batched(enc_s, data.xs), batched(enc_t, data.xt)  # frozen encoders
        self.history["bottleneck_norm"] = {"source": _mean_norm(zs), "target": _mean_norm(zt)}
        self._feature_norm().fit(zs)
        # Stage 3 stops on a held-out split of the source (head_select="source", the
        # paper's), or on the labelled target windows seen through the frozen target
        # encoder ("target", which stopped too early in trials: docs/decisions.md, D-04).
        val: list[torch.Tensor | ScaledRows] | None = [zt, data.yt] if s.head_select == "target" else None
        self._fit_head(zs, data.ys, rng, "head_source", s.head_lr, val)
        self.history["head_source"]["target_score_before_finetune"] = self._score(batched(head, zt), data.yt)
        self._fit_head(zt, data.yt, rng, "head_target", s.finetune_lr)

    def _fit_head(
        self,
        z: torch.Tensor,
        y: torch.Tensor,
        rng: np.random.Generator,
        stage: str,
        lr: float,
        val: list[torch.Tensor | ScaledRows] | None = None,
    ) -> None:
        """Steps 3 and 4: the head alone on frozen features, to convergence (class-wise
        MMD shrinks the bottleneck norms, so a short schedule under-fits)."""
        head = self.nets["head"]
        self.fit_supervised([head], head, z, y, rng, stage=stage, lr=lr, max_epochs=self.settings.head_max_epochs, val_tensors=val)

    def _train_autoencoders(self, data: FitData, rng: np.random.Generator) -> None:
        s_idx, t_idx, info = match_classes(data.gs.cpu().numpy(), data.gt.cpu().numpy(), rng)
        ae_s, ae_t = self.nets["ae_source"], self.nets["ae_target"]
        beta, kind, bs = self.settings.beta, self.settings.mmd, self.settings.batch_size
        xu = data.xu

        def loss_fn(batch: tuple[torch.Tensor, ...], training: bool) -> torch.Tensor:
            si, ti = batch
            xs, xt = data.xs[si], data.xt[ti]
            zs, rs = spread(ae_s, xs)
            zt, rt = spread(ae_t, xt)
            align = _mmd(kind, zs, data.gs[si], zt, data.gt[ti])
            recon_t = bce_reconstruction(rt, xt)
            if training and xu is not None:
                xu_b = xu[torch.from_numpy(rng.integers(0, len(xu), size=bs))]
                recon_t = 0.5 * (recon_t + bce_reconstruction(spread(ae_t, xu_b)[1], xu_b))
            return bce_reconstruction(rs, xs) + recon_t + beta * align

        idx = [torch.from_numpy(s_idx), torch.from_numpy(t_idx)]
        hist = train([ae_s, ae_t], loss_fn, idx, self.train_config(), rng, stage="autoencoders", progress=self.progress)
        self.history["autoencoders"] = hist | {"matching": info} | self._stage1_parts(data, s_idx, t_idx)

    @torch.no_grad()
    def _stage1_parts(self, data: FitData, s_idx: np.ndarray, t_idx: np.ndarray) -> dict[str, float]:
        """Final reconstruction and alignment losses on all pairs (for reports), a block at a time."""
        self.nets.eval()
        ae_s, ae_t = self._autoencoder("source"), self._autoencoder("target")
        xs, xt = data.xs.take(s_idx), data.xt.take(t_idx)
        zs, zt = batched(ae_s.encoder, xs), batched(ae_t.encoder, xt)
        return {
            "recon_source": _mean_reconstruction(ae_s, xs),
            "recon_target": _mean_reconstruction(ae_t, xt),
            "mmd": float(_mmd(self.settings.mmd, zs, data.gs[s_idx], zt, data.gt[t_idx])),
        }

    def _target_outputs(self, x: torch.Tensor) -> torch.Tensor:
        outputs: torch.Tensor = self.nets["head"](self._embed_target(x))
        return outputs

    def _embed_target(self, x: torch.Tensor) -> torch.Tensor:
        features: torch.Tensor = self._autoencoder("target").encoder(x)
        return features

    def embed_source(self, X_source: np.ndarray) -> np.ndarray:
        """Bottleneck features of source windows (for t-SNE pictures of the alignment)."""
        return self._infer(self._autoencoder("source").encoder, self.scale("source", X_source)).cpu().numpy()


class FeatureNorm(nn.Module):
    """Fixed per-feature standardisation of the bottleneck with SOURCE statistics,
    applied alike to both domains (so the alignment is kept). Class-wise MMD shrinks
    the bottleneck norms; unscaled, a softmax head on them under-fits (design note),
    and a head that sits on collapsed features predicts one class."""

    mean: torch.Tensor  # buffers, saved with the weights
    scale: torch.Tensor

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("scale", torch.ones(dim))

    def fit(self, z: torch.Tensor) -> None:
        self.mean.copy_(z.mean(dim=0))
        # Dead units (constant 0) keep scale 1 instead of dividing by 0.
        std = z.std(dim=0) if len(z) > 1 else torch.zeros_like(self.scale)
        self.scale.copy_(torch.where(std > 1e-8, std, torch.ones_like(std)))

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return (z - self.mean) / self.scale


def match_classes(gs: np.ndarray, gt: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """Algorithm 1, step 1: per class, resample the smaller domain (with replacement)
    up to the larger one's count; return row-aligned (source, target) indices sorted
    by class. Classes missing from either domain cannot be paired and are left out
    of stage 2 (listed in the returned info)."""
    shared = np.intersect1d(gs, gt)
    if len(shared) == 0:
        raise ModelError(
            "source and labelled target share no class (for regression: no target value or range of values): "
            "SAEDA aligns classes, give target labels of the source's classes or range"
        )
    s_parts, t_parts = [], []
    for k in shared:
        s, t = np.flatnonzero(gs == k), np.flatnonzero(gt == k)
        n = max(len(s), len(t))
        s_parts.append(_resample(s, n, rng))
        t_parts.append(_resample(t, n, rng))
    info = {
        "pairs": int(sum(map(len, s_parts))),
        "unpaired_groups": sorted(int(g) for g in np.setxor1d(np.unique(gs), np.unique(gt))),
    }
    return np.concatenate(s_parts), np.concatenate(t_parts), info


def _resample(idx: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """All of idx plus random draws (with replacement) up to n rows."""
    if len(idx) >= n:
        return idx
    return np.concatenate([idx, rng.choice(idx, size=n - len(idx), replace=True)])


def _mmd(kind: str, zs: torch.Tensor, gs: torch.Tensor, zt: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
    if kind == "classwise":
        return classwise_mmd(zs, gs, zt, gt)
    if kind == "global":
        return gaussian_mmd(zs, zt)
    return linear_mmd(zs, zt)


def _mean_reconstruction(ae: AutoEncoder, x: ScaledRows, block: int = 256) -> float:
    """bce_reconstruction over every row of x (the mean of equal-sized rows' block means)."""
    total = sum(float(bce_reconstruction(ae(b)[1], b)) * len(b) for b in (x[i : i + block] for i in range(0, len(x), block)))
    return total / len(x)


def _mean_norm(z: torch.Tensor) -> float:
    return float(z.norm(dim=1).mean())
