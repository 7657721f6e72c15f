"""DANN (Ganin et al. 2016): domain-adversarial training through gradient reversal.

A domain discriminator (an MLP with ONE output logit, trained with sigmoid binary
cross-entropy: source = 1, target = 0) reads the shared bottleneck through a
gradient reversal layer R_lambda. One optimiser minimises

    supervised + domain_bce(D(R(z_source)), D(R(z_target)))

so the discriminator learns to tell the domains apart while the reversed gradient
drives both encoders to make them indistinguishable. lambda follows the paper's
schedule 2 / (1 + exp(-10 p)) - 1 over training progress p = steps done / the
steps of `max_epochs` epochs (times `domain_weight`, 1 by default). The target side is the labelled and the unlabelled target rows of the
step. Deviation from the paper: Adam at a fixed lr like every method here, not SGD
with the annealed lr. A softmax over one logit (as one well-known library ships)
is constant 1 and never trains; the tests check this discriminator does.
"""

from __future__ import annotations

from typing import Any

import torch

from saeda_model.adaptation_losses import dann_lambda, domain_accuracy, domain_bce, grad_reverse
from saeda_model.methods.adaptation import AdaptationMethod, Step
from saeda_model.methods.base import ModelError
from saeda_model.nets import make_head


class DANN(AdaptationMethod):
    """Domain-adversarial neural network; see the module docstring."""

    def __init__(self, *, domain_weight: float = 1.0, discriminator_hidden: int = 100, **kwargs: Any) -> None:
        if domain_weight < 0 or discriminator_hidden < 1:
            raise ModelError(f"domain_weight={domain_weight}, discriminator_hidden={discriminator_hidden}: need >= 0 and >= 1")
        super().__init__(**kwargs)
        self._add_config(domain_weight=domain_weight, discriminator_hidden=discriminator_hidden)

    def _build_extra(self) -> None:
        self.nets["discriminator"] = make_head(self.config["bottleneck"], 1, self.config["discriminator_hidden"]).to(self.device)

    def _adaptation_loss(self, step: Step) -> torch.Tensor:
        lambd = self.config["domain_weight"] * dann_lambda(step.progress)
        disc = self.nets["discriminator"]
        d_source = disc(grad_reverse(step.zs, lambd))
        d_target = disc(grad_reverse(torch.cat([step.zt, step.zu]), lambd))
        loss = domain_bce(d_source, d_target)
        self.log("domain_bce", loss.detach())
        self.log("domain_accuracy", domain_accuracy(d_source, d_target))
        self.log("lambda", lambd)
        return loss
