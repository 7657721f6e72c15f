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
minimise. Each method logs its terms per epoch into history["adaptation"]. Under
torchrun the encoders' forward is spread over the ranks (`distributed.spread`); what
reads the gathered features (head, discriminators) and VADA's and APE's perturbation
terms run on the whole global batch on every rank, alike.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass

import numpy as np
import torch

from saeda_model.distributed import spread
from saeda_model.methods.base import FitData, Method, threads
from saeda_model.training import batched, split_indices, train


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


def rms_radius(eps: float, x: torch.Tensor) -> float:
    """The per-sample L2 radius of a perturbation whose RMS per element is eps."""
    return eps * float(x[0].numel()) ** 0.5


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
        return self.nets["head"](z)

    def _supervised_loss(self, z: torch.Tensor, y: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
        return self.fitted.targets.loss(self._head_outputs(z), y)

    def _trained_modules(self) -> list[torch.nn.Module]:
        """What the main optimiser updates (VADA updates its discriminator apart)."""
        return list(self.nets.values())

    # ---- the loop ----------------------------------------------------------------

    def _target_outputs(self, x: torch.Tensor) -> torch.Tensor:
        return self._head_outputs(self._embed_target(x))

    def _embed_target(self, x: torch.Tensor) -> torch.Tensor:
        return self.nets["encoder_target"](x)

    def embed_source(self, X_source: np.ndarray) -> np.ndarray:
        """Bottleneck features of source windows (for pictures of the alignment)."""
        x = self.scale("source", X_source)
        with torch.no_grad(), threads(self.config["n_threads"]):
            self.nets.eval()
            return batched(self.nets["encoder_source"], x).cpu().numpy()

    def log(self, name: str, value: float) -> None:
        """Record one step's value of a term; history keeps the mean per epoch."""
        self._logs[name][self._epoch].append(float(value))

    def _fit(self, data: FitData, rng: np.random.Generator) -> None:
        cfg = self.train_config()
        s_tr, s_va = split_indices(len(data.xs), cfg.val_fraction, rng)
        t_tr, t_va = split_indices(len(data.xt), cfg.val_fraction, rng)
        unlabelled = data.xu if data.xu is not None else data.xt[t_tr]
        self._logs: dict[str, dict[int, list[float]]] = defaultdict(lambda: defaultdict(list))
        # epochs done and steps done; an epoch's length is the training loop's to
        # decide, so the planned total (DANN's p) is re-estimated after each epoch
        clock = {"epoch": 0, "steps": 0, "per_epoch": -(-len(s_tr) // cfg.batch_size)}

        def draw(n: int) -> torch.Tensor:
            return torch.from_numpy(rng.integers(0, n, size=cfg.batch_size))

        def loss_fn(batch: tuple[torch.Tensor, ...], training: bool) -> torch.Tensor:
            (si,) = batch
            if not training:
                return self._held_out_loss(data, si, t_va if len(t_va) else t_tr)
            self._epoch = clock["epoch"]
            ti = torch.from_numpy(t_tr)[draw(len(t_tr))]
            xu = unlabelled[draw(len(unlabelled))]
            step = self._step(data, si, ti, xu, min(1.0, clock["steps"] / (clock["per_epoch"] * cfg.max_epochs)))
            clock["steps"] += 1
            sup = 0.5 * (self._supervised_loss(step.zs, step.ys, step.gs) + self._supervised_loss(step.zt, step.yt, step.gt))
            self.log("supervised", sup.detach())
            return sup + self._adaptation_loss(step)

        def on_epoch(stage: str, epoch: int, max_epochs: int, train_loss: float, val_loss: float) -> None:
            clock["epoch"], clock["per_epoch"] = epoch, max(1, clock["steps"] // epoch)
            if self.progress is not None:
                self.progress(stage, epoch, max_epochs, train_loss, val_loss)

        rows = [torch.from_numpy(s_tr)]
        val = [torch.from_numpy(s_va)] if len(s_va) else None
        hist = train(self._trained_modules(), loss_fn, rows, cfg, rng, stage="adaptation", progress=on_epoch, val_tensors=val)
        hist["adaptation"] = {k: [float(np.mean(v[e])) for e in sorted(v)] for k, v in self._logs.items()}
        hist["held_out_target_rows"] = int(len(t_va))
        self.history["adaptation"] = hist
        del self._logs

    def _step(self, data: FitData, si: torch.Tensor, ti: torch.Tensor, xu: torch.Tensor, progress: float) -> Step:
        enc_s, enc_t = self.nets["encoder_source"], self.nets["encoder_target"]
        xs, xt = data.xs[si], data.xt[ti]
        return Step(
            xs, data.ys[si], data.gs[si], spread(enc_s, xs),
            xt, data.yt[ti], data.gt[ti], spread(enc_t, xt),
            xu, spread(enc_t, xu), progress,
        )  # fmt: skip

    def _held_out_loss(self, data: FitData, si: torch.Tensor, t_rows: np.ndarray) -> torch.Tensor:
        """Supervised loss on held-out source rows and the held-out labelled target
        (all of it each call: evaluate() weights the batches, so the target term
        enters the mean once)."""
        ti = torch.from_numpy(t_rows)
        zs = spread(self.nets["encoder_source"], data.xs[si])
        zt = spread(self.nets["encoder_target"], data.xt[ti])
        return 0.5 * (self._supervised_loss(zs, data.ys[si], data.gs[si]) + self._supervised_loss(zt, data.yt[ti], data.gt[ti]))
