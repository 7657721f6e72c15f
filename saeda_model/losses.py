"""SAEDA's losses as pure tensor functions (paper section II-B).

Each takes tensors and returns a scalar tensor; none holds state, so methods are
thin compositions of these. Shapes: features are (N, D); images are (N, C, H, W).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
import torch.nn.functional as F

# Bandwidths (squared-distance scales) of the multi-kernel MMD: a wide spread so
# that some kernel stays informative whatever the bottleneck's scale, as in the
# public Keras script's list of sigmas.
DEFAULT_BANDWIDTHS: tuple[float, ...] = (1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1, 5, 10, 15, 20, 25, 30, 35, 100, 1e3, 1e4, 1e5, 1e6)


def bce_reconstruction(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Self-reconstruction loss L_s / L_r (paper eq. after 1): binary cross-entropy.

    `logits` are the decoder's outputs before the sigmoid; `target` is the input in
    [0, 1]. Computed on logits for numerical stability; mean over all elements.
    """
    return F.binary_cross_entropy_with_logits(logits, target, reduction="mean")


def linear_mmd(zs: torch.Tensor, zt: torch.Tensor) -> torch.Tensor:
    """Centroid MMD (paper eq. 3): ||mean(zs) - mean(zt)||^2."""
    return (zs.mean(dim=0) - zt.mean(dim=0)).pow(2).sum()


def classwise_mmd(zs: torch.Tensor, ys: torch.Tensor, zt: torch.Tensor, yt: torch.Tensor) -> torch.Tensor:
    """Class-wise MMD (paper eq. 4): mean over classes of ||centroid_s^k - centroid_t^k||^2.

    `ys`, `yt` are integer group ids (class codes, or for regression the index of the
    unique target value). Only classes present in both domains count; the paper's
    batches always hold every class in both, and a class missing from one side has no
    centroid to compare. Returns 0 (with a gradient path) when no class is shared.
    """
    shared = torch.from_numpy(_shared_groups(ys, yt))
    if shared.numel() == 0:
        return zs.sum() * 0.0 + zt.sum() * 0.0
    cs = _centroids(zs, ys, shared)
    ct = _centroids(zt, yt, shared)
    return (cs - ct).pow(2).sum(dim=1).mean()


def _shared_groups(ys: torch.Tensor, yt: torch.Tensor) -> np.ndarray:
    return np.intersect1d(ys.detach().cpu().numpy(), yt.detach().cpu().numpy())


def _centroids(z: torch.Tensor, y: torch.Tensor, groups: torch.Tensor) -> torch.Tensor:
    """(K, D) mean feature of each group in `groups` (each must occur in `y`)."""
    onehot = (y.unsqueeze(0) == groups.to(y.device).unsqueeze(1)).to(z.dtype)  # (K, N)
    return onehot @ z / onehot.sum(dim=1, keepdim=True)


def gaussian_mmd(zs: torch.Tensor, zt: torch.Tensor, bandwidths: Sequence[float] = DEFAULT_BANDWIDTHS) -> torch.Tensor:
    """Global multi-bandwidth Gaussian-kernel MMD^2, biased estimator.

    k(a, b) = sum_s exp(-||a - b||^2 / (2 s)) over the bandwidths s; MMD^2 =
    mean k(s, s) + mean k(t, t) - 2 mean k(s, t) (Gretton et al. 2006), the form
    of the public Keras script for SAEDA. Clamped at 0 against round-off.
    """
    scales = torch.as_tensor(tuple(bandwidths), dtype=zs.dtype, device=zs.device)

    def kernel(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        # Expanded form rather than cdist: cdist's gradient is NaN at distance 0.
        d2 = (a.pow(2).sum(1, keepdim=True) + b.pow(2).sum(1) - 2.0 * a @ b.T).clamp_min(0.0)
        d2 = d2.unsqueeze(-1)  # (Na, Nb, 1)
        return torch.exp(-d2 / (2.0 * scales)).sum(dim=-1).mean()

    return (kernel(zs, zs) + kernel(zt, zt) - 2.0 * kernel(zs, zt)).clamp_min(0.0)
