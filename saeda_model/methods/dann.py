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

from dataclasses import dataclass

import torch

from saeda_model.adaptation_losses import dann_lambda, domain_accuracy, domain_bce, grad_reverse
from saeda_model.methods.adaptation import AdaptationMethod, Step
from saeda_model.methods.settings import MethodSettings, within
from saeda_model.nets import make_head


@dataclass(frozen=True)
class DANNSettings(MethodSettings):
    domain_weight: float = 1.0
    discriminator_hidden: int = 100

    def check(self) -> None:
        within("domain_weight", self.domain_weight, 0)
        within("discriminator_hidden", self.discriminator_hidden, 1)
        super().check()


class DANN(AdaptationMethod):
    """Domain-adversarial neural network; see the module docstring. Settings: `DANNSettings`."""

    settings_type = DANNSettings
    settings: DANNSettings

    def _build_extra(self) -> None:
        self.nets["discriminator"] = make_head(self.settings.bottleneck, 1, self.settings.discriminator_hidden).to(self.device)

    def _adaptation_loss(self, step: Step) -> torch.Tensor:
        lambd = self.settings.domain_weight * dann_lambda(step.progress)
        disc = self.nets["discriminator"]
        d_source = disc(grad_reverse(step.zs, lambd))
        d_target = disc(grad_reverse(torch.cat([step.zt, step.zu]), lambd))
        loss = domain_bce(d_source, d_target)
        step.terms.log("domain_bce", loss.detach())
        step.terms.log("domain_accuracy", domain_accuracy(d_source, d_target))
        step.terms.log("lambda", lambd)
        return loss
