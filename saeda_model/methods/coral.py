"""Deep CORAL (Sun & Saenko 2016) in the two-encoder, one-head frame.

loss = supervised (source + labelled target) + lambda * CORAL(z_source, z_unlabelled)
with CORAL = ||C_s - C_t||_F^2 / (4 d^2) on the shared bottleneck (d = its width).
The paper picks lambda so that classification and CORAL losses are of the same order
at the end of training; lambda = 1 is its default and ours (`coral_weight`).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from saeda_model.adaptation_losses import coral
from saeda_model.methods.adaptation import AdaptationMethod, Step
from saeda_model.methods.settings import MethodSettings, within


@dataclass(frozen=True)
class CORALSettings(MethodSettings):
    coral_weight: float = 1.0

    def check(self) -> None:
        within("coral_weight", self.coral_weight, 0)
        super().check()


class CORAL(AdaptationMethod):
    """Deep CORAL; see the module docstring. Settings: `CORALSettings`."""

    settings_type = CORALSettings
    settings: CORALSettings

    def _adaptation_loss(self, step: Step) -> torch.Tensor:
        value = coral(step.zs, step.zu)
        step.terms.log("coral", value.detach())
        return self.settings.coral_weight * value
