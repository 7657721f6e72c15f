"""Distill: cross-modal knowledge distillation over the rig's paired windows.

The rig's own product is pairs: both sensors at the same moments. A teacher (encoder
+ head on the source sensor) learns from the labelled source windows; the student
(encoder + head on the target sensor, the one the robot keeps) learns from

    loss = CE(student(x_target_labelled), y) + distill_weight * T^2 * KL(teacher(x_source_paired) / T || student(x_target_unlabelled) / T)

where row i of `X_source_paired` and of `X_target_unlabelled` are the same moment
(Hinton, Vinyals, Dean 2015; across modalities Gupta, Hoffman, Malik 2016 and
Lopez-Paz et al. 2016, generalized distillation). Regression: the student fits the
teacher's predictions on the pairs (squared error, standardised units) plus the
labelled targets. Every training step takes a minibatch of pairs (an epoch runs over
the pairs) and an equal-sized draw of labelled target windows; stopping is on a
held-out share of the pairs (the combined loss), as every stage here stops.

Without pairs there is nothing to distil: `fit` says so.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from saeda_model.adaptation_losses import distillation_loss
from saeda_model.distributed import spread
from saeda_model.methods.base import FitData, Method
from saeda_model.methods.checks import ModelError
from saeda_model.methods.settings import MethodSettings, above, within
from saeda_model.rows import ScaledRows
from saeda_model.training import batched, train


@dataclass(frozen=True)
class DistillSettings(MethodSettings):
    """The distillation's temperature and weight besides every method's settings."""

    temperature: float = 4.0
    distill_weight: float = 1.0
    # Stage length as SAEDA's (docs/decisions.md, D-01): on ~900 pairs the student's held-out
    # loss creeps down by 1e-4 for 100+ epochs without changing the accuracy.
    max_epochs: int = 60
    patience: int = 10
    min_delta: float = 1e-3

    def check(self) -> None:
        above("temperature", self.temperature, 0)
        within("distill_weight", self.distill_weight, 0)
        super().check()


class Distill(Method):
    """Teacher on the source, student on the target, taught on paired windows. Settings: `DistillSettings`."""

    settings_type = DistillSettings
    settings: DistillSettings

    def _build(self) -> None:
        self.nets["teacher_encoder"] = self.new_encoder("source")
        self.nets["teacher_head"] = self.new_head()
        self.nets["encoder"] = self.new_encoder("target")
        self.nets["head"] = self.new_head()

    def _teacher(self, x: torch.Tensor) -> torch.Tensor:
        outputs: torch.Tensor = self.nets["teacher_head"](self.nets["teacher_encoder"](x))
        return outputs

    def _fit(self, data: FitData, rng: np.random.Generator) -> None:
        if data.xsp is None or data.xu is None or len(data.xu) == 0:
            raise ModelError(
                "Distill needs paired windows: X_target_unlabelled and X_source_paired (the source's view of the same moments)"
            )
        teacher_modules = [self.nets["teacher_encoder"], self.nets["teacher_head"]]
        self.fit_supervised(teacher_modules, self._teacher, data.xs, data.ys, rng, stage="teacher")
        for m in teacher_modules:
            m.eval()
        taught = batched(self._teacher, data.xsp)  # fixed: the teacher is frozen from here on
        self._fit_student(data, data.xu, taught, rng)

    def _fit_student(self, data: FitData, xu: ScaledRows, taught: torch.Tensor, rng: np.random.Generator) -> None:
        """The student on the pairs' target views `xu` (taught: the teacher's outputs on their source views)."""
        s, encoding = self.settings, self.fitted.encoding
        cfg = self.train_config()

        def loss_fn(batch: tuple[torch.Tensor, ...], training: bool) -> torch.Tensor:
            (rows,) = batch
            paired = distillation_loss(
                spread(self._target_outputs, xu[rows]), taught[rows], problem=self.problem, temperature=s.temperature
            )
            ti = torch.from_numpy(rng.integers(0, len(data.xt), size=cfg.batch_size)) if training else torch.arange(len(data.xt))
            labelled = encoding.loss(spread(self._target_outputs, data.xt[ti]), data.yt[ti])
            return labelled + s.distill_weight * paired

        modules = [self.nets["encoder"], self.nets["head"]]
        hist = train(modules, loss_fn, [torch.arange(len(xu))], cfg, rng, stage="student", progress=self.progress)
        hist["score"] = self._score(batched(self._target_outputs, data.xt), data.yt)
        hist["teacher_agreement"] = self._agreement(batched(self._target_outputs, xu), taught)
        self.history["student"] = hist

    def _agreement(self, student: torch.Tensor, teacher: torch.Tensor) -> float:
        """How often the student's class on the pairs is the teacher's (R^2 to the teacher's predictions)."""
        if self.problem == "classification":
            return float((student.argmax(dim=1) == teacher.argmax(dim=1)).double().mean())
        return self._score(student, teacher)

    def _target_outputs(self, x: torch.Tensor) -> torch.Tensor:
        outputs: torch.Tensor = self.nets["head"](self._embed_target(x))
        return outputs

    def _embed_target(self, x: torch.Tensor) -> torch.Tensor:
        features: torch.Tensor = self.nets["encoder"](x)
        return features
