"""APE (Kim & Kim 2020): attract, perturb and explore, for semi-supervised DA.

The head is a cosine-similarity prototype classifier: logits_k = cos(z, w_k) / T
with T = 0.05 (the paper's temperature). The loss of each step, with the authors'
weights (their released main.py):

- supervised: cross-entropy on source and labelled target rows (weight 1);
- attraction (10): Gaussian-kernel MMD^2 (sigma 1, 2, 5, 10) between the normalised
  features of the labelled rows and of the unlabelled target rows: pulls the
  unlabelled target onto the labelled distribution (the intra-domain discrepancy);
- exploration (1): cross-entropy toward its own prediction for each unlabelled
  target row whose prediction entropy is below `explore_threshold` (0.5 nats, the
  authors' value for their deeper network): pushes the reliable rows onto their
  prototypes;
- perturbation (1; the authors' code has 10): perturb the labelled and unlabelled
  target inputs along the direction that most increases the prediction entropy
  (toward the class boundaries; one power iteration with xi = 1), then
  KL(clean || perturbed) consistency. `perturb_eps` is the perturbation's RMS per
  input element (L2 radius eps * sqrt(C*H*W); 0.02 on inputs in [0, 1], about the
  authors' radius 25 on normalised 224x224 RGB images).
Deviations: the authors share one pretrained backbone between domains; here the
target has an encoder of its own, trained from scratch by a few labels, and the
authors' perturbation weight 10 collapsed it onto one class in our synthetic test,
while 1 did not (so 1 is the default). The authors take a second optimiser step for
the perturbation term; here all terms share one step.
Regression (the paper's sandpaper table): the prototypes are the unique target
values (grits); the prediction is the softmax-weighted mean of those values.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from saeda_model.adaptation_losses import ape_attraction, ape_exploration, ape_perturbation, cosine_logits
from saeda_model.methods.adaptation import AdaptationMethod, Step, rms_radius
from saeda_model.methods.settings import MethodSettings, above, within


class PrototypeHead(nn.Module):
    """K learnable prototypes; outputs cos(z, w_k) / temperature."""

    def __init__(self, bottleneck: int, n_prototypes: int, temperature: float) -> None:
        super().__init__()
        self.prototypes = nn.Parameter(torch.randn(n_prototypes, bottleneck) / bottleneck**0.5)
        self.temperature = temperature

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return cosine_logits(z, self.prototypes, self.temperature)


@dataclass(frozen=True)
class APESettings(MethodSettings):
    temperature: float = 0.05
    attract_weight: float = 10.0
    explore_weight: float = 1.0
    perturb_weight: float = 1.0
    explore_threshold: float = 0.5
    perturb_eps: float = 0.02

    def check(self) -> None:
        above("temperature", self.temperature, 0)
        for name in ("attract_weight", "explore_weight", "perturb_weight", "explore_threshold", "perturb_eps"):
            within(name, getattr(self, name), 0)
        super().check()


class APE(AdaptationMethod):
    """Attract, perturb and explore; see the module docstring. Settings: `APESettings`."""

    settings_type = APESettings
    settings: APESettings

    def _new_shared_head(self) -> nn.Module:
        n = len(self.fitted.encoding.levels)  # classes, or the regression groups
        return PrototypeHead(self.settings.bottleneck, n, self.settings.temperature).to(self.device)

    def _head_outputs(self, z: torch.Tensor) -> torch.Tensor:
        logits: torch.Tensor = self.nets["head"](z)
        if self.problem == "classification":
            return logits
        t = self.fitted.encoding
        standardised = (np.asarray(t.levels, dtype=np.float64) - t.mean) / t.std
        values = torch.as_tensor(standardised, dtype=logits.dtype, device=logits.device)
        return (F.softmax(logits, dim=1) @ values).unsqueeze(1)

    def _supervised_loss(self, z: torch.Tensor, y: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
        return F.cross_entropy(self.nets["head"](z), g)

    def _adaptation_loss(self, step: Step) -> torch.Tensor:
        s, head, enc_t = self.settings, self.nets["head"], self.nets["encoder_target"]
        attract = ape_attraction(torch.cat([step.zs, step.zt]), step.zu)
        explore = ape_exploration(head(step.zu), s.explore_threshold)
        x = torch.cat([step.xt, step.xu])
        perturb = ape_perturbation(lambda v: head(enc_t(v)), x, rms_radius(s.perturb_eps, x))
        step.terms.log("attraction", attract.detach())
        step.terms.log("exploration", explore.detach())
        step.terms.log("perturbation", perturb.detach())
        return s.attract_weight * attract + s.explore_weight * explore + s.perturb_weight * perturb
