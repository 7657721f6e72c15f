"""VADA (Shu et al. 2018, the DIRT-T paper's first stage) in the two-encoder frame.

    min  supervised + lambda_d * L_d + lambda_s * L_v(source) + lambda_t * (L_c + L_v(target))

- L_d: domain confusion. A one-logit discriminator on the shared bottleneck is
  trained on its own (its own Adam, one step per training step, on detached
  features: source = 1, target = 0); the encoders then minimise the BCE with the
  labels flipped (DIRT-T's code, rather than DANN's gradient reversal).
- L_v: virtual adversarial training, KL(f(x) || f(x + r_adv)) with one power
  iteration, xi = 1e-6; `vat_eps` is r_adv's RMS per input element (L2 radius
  eps * sqrt(C*H*W), so one setting fits lidar and radar frames of any size); 0.05
  on inputs in [0, 1] by default, about DIRT-T's radius 3.5 on 32x32x3 digits.
- L_c: conditional entropy of the target predictions (cluster assumption).
Weights: lambda_d = 1e-2, lambda_s = 1, lambda_t = 1e-2, the defaults of the DIRT-T
authors' code (run_dirtt.py: dw, sw, tw); the paper tunes lambda_t per task among
{1e-2, 1}. The target side of L_d and L_c, L_v(target) use the unlabelled rows (L_d
also the labelled target rows). Regression (the paper's sandpaper table): L_c has no
meaning for a real-valued output and is left out; L_v uses the squared difference of
the outputs in place of the KL.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from saeda_model.adaptation_losses import conditional_entropy, domain_accuracy, domain_bce, vat_loss
from saeda_model.distributed import average_gradients
from saeda_model.methods.adaptation import AdaptationMethod, Step, TermLog, rms_radius
from saeda_model.methods.settings import MethodSettings, above, within
from saeda_model.nets import make_head


@dataclass(frozen=True)
class VADASettings(MethodSettings):
    lambda_d: float = 1e-2
    lambda_s: float = 1.0
    lambda_t: float = 1e-2
    vat_eps: float = 0.05
    vat_xi: float = 1e-6
    discriminator_hidden: int = 100

    def check(self) -> None:
        for name in ("lambda_d", "lambda_s", "lambda_t", "vat_eps"):
            within(name, getattr(self, name), 0)
        above("vat_xi", self.vat_xi, 0)
        within("discriminator_hidden", self.discriminator_hidden, 1)
        super().check()


class VADA(AdaptationMethod):
    """Virtual adversarial domain adaptation; see the module docstring. Settings: `VADASettings`."""

    settings_type = VADASettings
    settings: VADASettings

    def _build_extra(self) -> None:
        disc = make_head(self.settings.bottleneck, 1, self.settings.discriminator_hidden).to(self.device)
        self.nets["discriminator"] = disc
        self._disc_opt = torch.optim.Adam(disc.parameters(), lr=self.settings.lr)

    def _trained_modules(self) -> list[torch.nn.Module]:
        return [m for name, m in self.nets.items() if name != "discriminator"]

    def _adaptation_loss(self, step: Step) -> torch.Tensor:
        s = self.settings
        z_target = torch.cat([step.zt, step.zu])
        self._train_discriminator(step.zs.detach(), z_target.detach(), step.terms)
        disc = self.nets["discriminator"]
        confusion = domain_bce(disc(step.zs), disc(z_target), confuse=True)
        enc_s, enc_t = self.nets["encoder_source"], self.nets["encoder_target"]
        vat_s = self._vat(lambda x: self._head_outputs(enc_s(x)), step.xs)
        vat_t = self._vat(lambda x: self._head_outputs(enc_t(x)), step.xu)
        loss = s.lambda_d * confusion + s.lambda_s * vat_s + s.lambda_t * vat_t
        step.terms.log("confusion", confusion.detach())
        step.terms.log("vat_source", vat_s.detach())
        step.terms.log("vat_target", vat_t.detach())
        if self.problem == "classification":
            ent = conditional_entropy(self._head_outputs(step.zu))
            step.terms.log("entropy_target", ent.detach())
            loss = loss + s.lambda_t * ent
        return loss

    def _vat(self, fn: Callable[[torch.Tensor], torch.Tensor], x: torch.Tensor) -> torch.Tensor:
        return vat_loss(fn, x, rms_radius(self.settings.vat_eps, x), xi=self.settings.vat_xi, problem=self.problem)

    def _train_discriminator(self, zs: torch.Tensor, zt: torch.Tensor, terms: TermLog) -> None:
        disc = self.nets["discriminator"]
        self._disc_opt.zero_grad(set_to_none=True)
        d_source, d_target = disc(zs), disc(zt)
        loss = domain_bce(d_source, d_target)
        torch.autograd.backward(loss)
        average_gradients(disc.parameters())  # under torchrun: alike on every rank, also where float round-off differs
        self._disc_opt.step()
        # the main step's backward also reaches the discriminator; zeroed above next time
        terms.log("domain_bce", loss.detach())
        terms.log("domain_accuracy", domain_accuracy(d_source, d_target))
