"""The baselines' adaptation losses as pure tensor functions.

Each takes tensors (and, for the adversarial perturbations, a function of the
input) and returns a tensor; none holds state, so the methods in
`saeda_model.methods` are thin compositions of these. Features are (N, D), logits
(N, K) for classification or (N, 1) standardised values for regression.

Papers:
- Deep CORAL: B. Sun, K. Saenko, "Deep CORAL: correlation alignment for deep domain
  adaptation", ECCV workshops 2016.
- DANN: Y. Ganin et al., "Domain-adversarial training of neural networks", JMLR 2016.
- VADA: R. Shu, H. Bui, H. Narui, S. Ermon, "A DIRT-T approach to unsupervised domain
  adaptation", ICLR 2018 (virtual adversarial training after T. Miyato et al.,
  "Virtual adversarial training", TPAMI 2018).
- APE: T. Kim, C. Kim, "Attract, perturb, and explore: learning a feature alignment
  network for semi-supervised domain adaptation", ECCV 2020.
- Distillation: G. Hinton, O. Vinyals, J. Dean, "Distilling the knowledge in a neural
  network", 2015; across modalities S. Gupta, J. Hoffman, J. Malik, "Cross modal
  distillation for supervision transfer", CVPR 2016.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
import torch.nn.functional as F

from saeda_model.losses import gaussian_mmd

# APE's attraction kernel widths (sigma = 1, 2, 5, 10 in the authors' code), written
# as the squared-distance scales that losses.gaussian_mmd takes (sigma^2).
APE_BANDWIDTHS: tuple[float, ...] = (1.0, 4.0, 25.0, 100.0)


# ---- CORAL -----------------------------------------------------------------------


def covariance(z: torch.Tensor) -> torch.Tensor:
    """(D, D) unbiased feature covariance, as in Deep CORAL (divides by N - 1)."""
    centred = z - z.mean(dim=0, keepdim=True)
    return centred.T @ centred / max(len(z) - 1, 1)


def coral(zs: torch.Tensor, zt: torch.Tensor) -> torch.Tensor:
    """Deep CORAL loss (Sun & Saenko 2016, eq. 1): ||C_s - C_t||_F^2 / (4 d^2)."""
    d = zs.shape[1]
    return (covariance(zs) - covariance(zt)).pow(2).sum() / (4.0 * d * d)


# ---- DANN ------------------------------------------------------------------------


class _GradientReversal(torch.autograd.Function):
    """Identity forward, gradient times -lambda backward (Ganin et al. 2016, sec. 5.2)."""

    @staticmethod
    def forward(ctx, x: torch.Tensor, lambd: float) -> torch.Tensor:
        ctx.lambd = lambd
        return x.view_as(x)

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> tuple[torch.Tensor, None]:
        return -ctx.lambd * grad, None


def grad_reverse(x: torch.Tensor, lambd: float = 1.0) -> torch.Tensor:
    """The gradient reversal layer R_lambda: forward is x, backward is -lambda * grad."""
    return _GradientReversal.apply(x, float(lambd))


def dann_lambda(p: float) -> float:
    """DANN's adaptation-factor schedule: 2 / (1 + exp(-10 p)) - 1 for progress p in [0, 1]."""
    return 2.0 / (1.0 + math.exp(-10.0 * p)) - 1.0


def domain_bce(logits_source: torch.Tensor, logits_target: torch.Tensor, *, confuse: bool = False) -> torch.Tensor:
    """Binary cross-entropy of a ONE-logit domain discriminator, each domain weighted 1/2.

    Source is label 1 and target label 0 (the discriminator's loss); `confuse=True`
    flips the labels, the feature extractor's domain-confusion loss of VADA/DIRT-T.
    A sigmoid on one logit, never a softmax: a softmax over a single logit is always
    1, its loss constant 0, and such a discriminator never trains.
    """
    ones, zeros = torch.ones_like(logits_source), torch.zeros_like(logits_target)
    src_label, trg_label = (torch.zeros_like(logits_source), torch.ones_like(logits_target)) if confuse else (ones, zeros)
    return 0.5 * (
        F.binary_cross_entropy_with_logits(logits_source, src_label) + F.binary_cross_entropy_with_logits(logits_target, trg_label)
    )


@torch.no_grad()
def domain_accuracy(logits_source: torch.Tensor, logits_target: torch.Tensor) -> float:
    """Share of rows the discriminator puts on the right side (source logit > 0, target < 0)."""
    right = (logits_source > 0).sum() + (logits_target <= 0).sum()
    return float(right) / (logits_source.numel() + logits_target.numel())


# ---- entropy, divergences --------------------------------------------------------


def row_entropy(logits: torch.Tensor) -> torch.Tensor:
    """(N,) entropy of softmax(logits) per row, in nats."""
    logp = F.log_softmax(logits, dim=1)
    return -(logp.exp() * logp).sum(dim=1)


def conditional_entropy(logits: torch.Tensor) -> torch.Tensor:
    """Conditional entropy (VADA's L_c, Grandvalet & Bengio 2005): mean row entropy."""
    return row_entropy(logits).mean()


def prediction_divergence(clean: torch.Tensor, perturbed: torch.Tensor, *, problem: str = "classification") -> torch.Tensor:
    """D(clean || perturbed): KL of the softmaxes (mean over rows), or for regression the
    mean squared difference of the outputs. `clean` is treated as fixed (detached)."""
    clean = clean.detach()
    if problem == "regression":
        return (clean - perturbed).pow(2).sum(dim=1).mean()
    logp = F.log_softmax(clean, dim=1)
    return (logp.exp() * (logp - F.log_softmax(perturbed, dim=1))).sum(dim=1).mean()


def unit_rows(d: torch.Tensor) -> torch.Tensor:
    """Each sample of d scaled to unit L2 norm over all its non-batch dimensions."""
    norms = d.flatten(1).norm(dim=1).clamp_min(1e-12)
    return d / norms.view(-1, *([1] * (d.dim() - 1)))


def adversarial_direction(
    fn: Callable[[torch.Tensor], torch.Tensor],
    x: torch.Tensor,
    objective: Callable[[torch.Tensor], torch.Tensor],
    xi: float = 1e-6,
) -> torch.Tensor:
    """One power iteration (Miyato et al.): unit per-sample direction r that most
    increases objective(fn(x + r)), from the gradient at x + xi * (random unit d).

    Only x gets a gradient; fn's parameters are left untouched. Uses torch's RNG.
    """
    d = unit_rows(torch.randn_like(x))
    x_hat = (x.detach() + xi * d).requires_grad_(True)
    (grad,) = torch.autograd.grad(objective(fn(x_hat)), [x_hat])
    return unit_rows(grad).detach()


def vat_loss(
    fn: Callable[[torch.Tensor], torch.Tensor], x: torch.Tensor, eps: float, *, xi: float = 1e-6, problem: str = "classification"
) -> torch.Tensor:
    """Virtual adversarial loss (VADA's L_v): D(fn(x) || fn(x + eps * r_adv)), r_adv the
    per-sample unit direction that most increases that divergence; eps is the L2
    radius of the perturbation per sample (inputs in [0, 1])."""
    clean = fn(x).detach()
    r = adversarial_direction(fn, x, lambda out: prediction_divergence(clean, out, problem=problem), xi)
    return prediction_divergence(clean, fn(x.detach() + eps * r), problem=problem)


# ---- APE -------------------------------------------------------------------------


def cosine_logits(z: torch.Tensor, prototypes: torch.Tensor, temperature: float) -> torch.Tensor:
    """APE's prototype classifier: cos(z, w_k) / T for every class prototype w_k (K, D)."""
    return F.normalize(z, dim=1) @ F.normalize(prototypes, dim=1).T / temperature


def ape_attraction(latent_labelled: torch.Tensor, latent_unlabelled: torch.Tensor) -> torch.Tensor:
    """APE's attraction: Gaussian MMD^2 (sigma 1, 2, 5, 10) between the L2-normalised
    features of the labelled rows (source and labelled target) and of the unlabelled
    target rows, which pulls the unlabelled target onto the labelled distribution."""
    return gaussian_mmd(F.normalize(latent_labelled, dim=1), F.normalize(latent_unlabelled, dim=1), APE_BANDWIDTHS)


def ape_exploration(logits_unlabelled: torch.Tensor, threshold: float) -> torch.Tensor:
    """APE's exploration: cross-entropy toward their own argmax for the unlabelled
    target rows whose prediction entropy is below `threshold` (the reliable ones),
    averaged over those rows; 0 (with a gradient path) when none is reliable."""
    ent = row_entropy(logits_unlabelled).detach()
    mask = (ent < threshold).to(logits_unlabelled.dtype)
    pseudo = logits_unlabelled.detach().argmax(dim=1)
    ce = F.cross_entropy(logits_unlabelled, pseudo, reduction="none")
    return (mask * ce).sum() / (mask.sum() + 1e-5)


def ape_perturbation(fn: Callable[[torch.Tensor], torch.Tensor], x: torch.Tensor, eps: float, *, xi: float = 1.0) -> torch.Tensor:
    """APE's perturbation: move each target input by eps along the direction that most
    increases its prediction entropy (toward the decision boundaries), then penalise
    KL(clean || perturbed), so the features of a class stay on its side."""
    clean = fn(x).detach()
    r = adversarial_direction(fn, x, conditional_entropy, xi)
    return prediction_divergence(clean, fn(x.detach() + eps * r))


# ---- cross-modal distillation ------------------------------------------------------


def distillation_kl(student_logits: torch.Tensor, teacher_logits: torch.Tensor, temperature: float) -> torch.Tensor:
    """Hinton et al.: T^2 * KL(softmax(teacher / T) || softmax(student / T)), mean over rows.

    The T^2 keeps the gradient's size independent of T (their section 2)."""
    t = float(temperature)
    student, teacher = F.log_softmax(student_logits / t, dim=1), F.log_softmax(teacher_logits / t, dim=1)
    return F.kl_div(student, teacher, log_target=True, reduction="batchmean") * t * t


def distillation_loss(student_outputs: torch.Tensor, teacher_outputs: torch.Tensor, *, problem: str, temperature: float) -> torch.Tensor:
    """The student's term on paired windows: softened KL (classification), or the squared
    error to the teacher's (standardised) predictions (regression)."""
    if problem == "classification":
        return distillation_kl(student_outputs, teacher_outputs, temperature)
    return F.mse_loss(student_outputs, teacher_outputs)
