"""The common frame of the adaptation baselines (CORAL, DANN, VADA, APE).

Heterogeneous semi-supervised DA: source and target may differ in C, H and W, so
each domain has its own encoder (`nets.Encoder`) into ONE shared bottleneck, read by
ONE shared head. Every training step takes a minibatch of source rows (the epoch runs
over the source), an equal-sized draw of labelled target rows and one of unlabelled
target rows (the labelled target stands in when no unlabelled windows are given):

    loss = 0.5 * (L_sup(source) + L_sup(labelled target)) + method's adaptation terms

The equal halves are how the semi-supervised DA papers batch (MME/APE: equal source
and labelled-target batches, one cross-entropy over their union). Stopping: the
held-out loss is the same supervised mean on held-out source and held-out labelled
target rows (each split like every other method's, `training.split_indices`; under
10 labelled target rows none is held out and the training ones stand in); the
adaptation terms are left out of it because an adversarial term is no quantity to
minimise. Each method logs its terms on `step.terms`, and history["adaptation"]
keeps their mean per epoch. Under torchrun the encoders' forward is spread over the ranks (`distributed.spread`); what
reads the gathered features (head, discriminators) and VADA's and APE's perturbation
terms run on the whole global batch on every rank, alike.
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass

import numpy as np
import torch

from saeda_model.distributed import spread
from saeda_model.methods.base import FitData, Method
from saeda_model.training import split_indices, train


@dataclass
class Step:
    """One training step's tensors: images, encoded labels and groups, features."""

    xs: torch.Tensor
    ys: torch.Tensor
    gs: torch.Tensor
    zs: torch.Tensor
    xt: torch.Tensor
    yt: torch.Tensor
    gt: torch.Tensor
    zt: torch.Tensor
    xu: torch.Tensor
    zu: torch.Tensor
    progress: float  # share of the planned steps done, in [0, 1] (DANN's p)
    terms: TermLog  # where the method logs this step's values of its terms


class TermLog:
    """Each adaptation term's value per step, kept as one mean per epoch (history["adaptation"])."""

    def __init__(self) -> None:
        self.means: dict[str, list[float]] = {}
        self._this_epoch: dict[str, list[float]] = defaultdict(list)

    def log(self, name: str, value: float | torch.Tensor) -> None:
        self._this_epoch[name].append(float(value))

    def end_epoch(self) -> None:
        for name, values in self._this_epoch.items():
            self.means.setdefault(name, []).append(float(np.mean(values)))
        self._this_epoch.clear()


@dataclass
class Schedule:
    """How far training is, for schedules (DANN's p): the share of the planned steps done.
    An epoch's length is the training loop's to decide, so the plan (steps per epoch
    times `max_epochs`) is re-estimated at each epoch's end."""

    max_epochs: int
    steps_per_epoch: int
    steps: int = 0

    def progress(self) -> float:
        return min(1.0, self.steps / (self.steps_per_epoch * self.max_epochs))

    def end_epoch(self, epoch: int) -> None:
        self.steps_per_epoch = max(1, self.steps // epoch)


def rms_radius(eps: float, x: torch.Tensor) -> float:
    """The per-sample L2 radius of a perturbation whose RMS per element is eps."""
    return eps * math.sqrt(x[0].numel())


class AdaptationMethod(Method):
    """Two encoders, one head; subclasses add `_adaptation_loss` (and maybe nets)."""

    def _build(self) -> None:
        self.nets["encoder_source"] = self.new_encoder("source")
        self.nets["encoder_target"] = self.new_encoder("target")
        self.nets["head"] = self._new_shared_head()
        self._build_extra()

    def _new_shared_head(self) -> torch.nn.Module:
        return self.new_head()

    def _build_extra(self) -> None:
        """Networks of the method besides encoders and head (e.g. a discriminator)."""

    # ---- what subclasses write ---------------------------------------------------

    def _adaptation_loss(self, step: Step) -> torch.Tensor:
        raise NotImplementedError

    def _head_outputs(self, z: torch.Tensor) -> torch.Tensor:
        """Head outputs on bottleneck features (APE replaces the head's meaning)."""
        outputs: torch.Tensor = self.nets["head"](z)
        return outputs

    def _supervised_loss(self, z: torch.Tensor, y: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
        return self.fitted.encoding.loss(self._head_outputs(z), y)

    def _trained_modules(self) -> list[torch.nn.Module]:
        """What the main optimiser updates (VADA updates its discriminator apart)."""
        return list(self.nets.values())

    # ---- the loop ----------------------------------------------------------------

    def _target_outputs(self, x: torch.Tensor) -> torch.Tensor:
        return self._head_outputs(self._embed_target(x))

    def _embed_target(self, x: torch.Tensor) -> torch.Tensor:
        features: torch.Tensor = self.nets["encoder_target"](x)
        return features

    def embed_source(self, X_source: np.ndarray) -> np.ndarray:
        """Bottleneck features of source windows (for pictures of the alignment)."""
        return self._infer(self.nets["encoder_source"], self.scale("source", X_source)).cpu().numpy()

    def _fit(self, data: FitData, rng: np.random.Generator) -> None:
        cfg = self.train_config()
        s_tr, s_va = split_indices(len(data.xs), cfg.val_fraction, rng)
        t_tr, t_va = split_indices(len(data.xt), cfg.val_fraction, rng)
        unlabelled = data.xu if data.xu is not None else data.xt[t_tr]
        terms, schedule = TermLog(), Schedule(cfg.max_epochs, -(-len(s_tr) // cfg.batch_size))

        def draw(n: int) -> torch.Tensor:
            return torch.from_numpy(rng.integers(0, n, size=cfg.batch_size))

        def loss_fn(batch: tuple[torch.Tensor, ...], training: bool) -> torch.Tensor:
            (si,) = batch
            if not training:
                return self._held_out_loss(data, si, t_va if len(t_va) else t_tr)
            ti = torch.from_numpy(t_tr)[draw(len(t_tr))]
            step = self._step(data, si, ti, unlabelled[draw(len(unlabelled))], schedule.progress(), terms)
            schedule.steps += 1
            sup = 0.5 * (self._supervised_loss(step.zs, step.ys, step.gs) + self._supervised_loss(step.zt, step.yt, step.gt))
            terms.log("supervised", sup.detach())
            return sup + self._adaptation_loss(step)

        def end_epoch(epoch: int) -> None:
            schedule.end_epoch(epoch)
            terms.end_epoch()

        rows = [torch.from_numpy(s_tr)]
        val = [torch.from_numpy(s_va)] if len(s_va) else None
        hist = train(
            self._trained_modules(),
            loss_fn,
            rows,
            cfg,
            rng,
            stage="adaptation",
            progress=self.progress,
            on_epoch=end_epoch,
            val_tensors=val,
        )
        hist["adaptation"] = terms.means
        hist["held_out_target_rows"] = int(len(t_va))
        self.history["adaptation"] = hist

    def _step(self, data: FitData, si: torch.Tensor, ti: torch.Tensor, xu: torch.Tensor, progress: float, terms: TermLog) -> Step:
        enc_s, enc_t = self.nets["encoder_source"], self.nets["encoder_target"]
        xs, xt = data.xs[si], data.xt[ti]
        return Step(
            xs,
            data.ys[si],
            data.gs[si],
            spread(enc_s, xs),
            xt,
            data.yt[ti],
            data.gt[ti],
            spread(enc_t, xt),
            xu,
            spread(enc_t, xu),
            progress,
            terms,
        )

    def _held_out_loss(self, data: FitData, si: torch.Tensor, t_rows: np.ndarray) -> torch.Tensor:
        """Supervised loss on held-out source rows and the held-out labelled target
        (all of it each call: evaluate() weights the batches, so the target term
        enters the mean once)."""
        ti = torch.from_numpy(t_rows)
        zs = spread(self.nets["encoder_source"], data.xs[si])
        zt = spread(self.nets["encoder_target"], data.xt[ti])
        return 0.5 * (self._supervised_loss(zs, data.ys[si], data.gs[si]) + self._supervised_loss(zt, data.yt[ti], data.gt[ti]))
