"""Deep CORAL (Sun & Saenko 2016) in the two-encoder, one-head frame.

loss = supervised (source + labelled target) + lambda * CORAL(z_source, z_unlabelled)
with CORAL = ||C_s - C_t||_F^2 / (4 d^2) on the shared bottleneck (d = its width).
The paper picks lambda so that classification and CORAL losses are of the same order
at the end of training; lambda = 1 is its default and ours (`coral_weight`).
"""

from __future__ import annotations

from typing import Any

import torch

from saeda_model.adaptation_losses import coral
from saeda_model.methods.adaptation import AdaptationMethod, Step
from saeda_model.methods.base import ModelError


class CORAL(AdaptationMethod):
    """Deep CORAL; see the module docstring."""

    def __init__(self, *, coral_weight: float = 1.0, **kwargs: Any) -> None:
        if coral_weight < 0:
            raise ModelError(f"coral_weight={coral_weight}: must be >= 0")
        super().__init__(**kwargs)
        self._add_config(coral_weight=coral_weight)

    def _adaptation_loss(self, step: Step) -> torch.Tensor:
        value = coral(step.zs, step.zu)
        self.log("coral", value.detach())
        return self.config["coral_weight"] * value
