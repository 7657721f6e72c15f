"""saeda_model.losses against plain numpy references on random data."""

import numpy as np
import pytest
import torch

from saeda_model.losses import DEFAULT_BANDWIDTHS, bce_reconstruction, classwise_mmd, gaussian_mmd, linear_mmd


def t(a: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.asarray(a, dtype=np.float64))


def test_bce_matches_numpy_and_is_stable_for_large_logits() -> None:
    rng = np.random.default_rng(0)
    logits, target = rng.normal(0, 3, (5, 2, 6, 7)), rng.random((5, 2, 6, 7))
    p = 1 / (1 + np.exp(-logits))
    ref = -np.mean(target * np.log(p) + (1 - target) * np.log(1 - p))
    assert float(bce_reconstruction(t(logits), t(target))) == pytest.approx(ref, rel=1e-10)
    big = bce_reconstruction(t(np.full((1, 1, 4, 4), 500.0)), t(np.zeros((1, 1, 4, 4))))
    assert float(big) == pytest.approx(500.0)


def test_linear_mmd_is_squared_centroid_distance() -> None:
    rng = np.random.default_rng(1)
    zs, zt = rng.normal(size=(20, 6)), rng.normal(1, 1, size=(13, 6))
    ref = np.sum((zs.mean(0) - zt.mean(0)) ** 2)
    assert float(linear_mmd(t(zs), t(zt))) == pytest.approx(ref, rel=1e-10)


def numpy_classwise(zs, ys, zt, yt) -> float:
    shared = sorted(set(ys) & set(yt))
    return float(np.mean([np.sum((zs[ys == k].mean(0) - zt[yt == k].mean(0)) ** 2) for k in shared]))


def test_classwise_mmd_matches_numpy_and_ignores_unshared_classes() -> None:
    rng = np.random.default_rng(2)
    zs, zt = rng.normal(size=(30, 5)), rng.normal(size=(25, 5))
    ys, yt = rng.integers(0, 4, 30), rng.integers(1, 5, 25)  # class 0 only in source, 4 only in target
    got = classwise_mmd(t(zs), torch.from_numpy(ys), t(zt), torch.from_numpy(yt))
    assert float(got) == pytest.approx(numpy_classwise(zs, ys, zt, yt), rel=1e-10)


def test_classwise_mmd_is_zero_for_aligned_classes_but_not_for_swapped_ones() -> None:
    rng = np.random.default_rng(3)
    centres = rng.normal(0, 5, (3, 4))
    ys = np.repeat(np.arange(3), 10)
    zs = centres[ys]
    assert float(classwise_mmd(t(zs), torch.from_numpy(ys), t(zs[::-1].copy()), torch.from_numpy(ys[::-1].copy()))) == pytest.approx(
        0, abs=1e-12
    )
    swapped = (ys + 1) % 3  # same global centroid, wrong classes
    assert float(linear_mmd(t(zs), t(zs))) == pytest.approx(0, abs=1e-12)
    assert float(classwise_mmd(t(zs), torch.from_numpy(ys), t(zs), torch.from_numpy(swapped))) > 1.0


def test_classwise_mmd_without_shared_classes_is_zero_with_gradient() -> None:
    zs = torch.ones(3, 2, requires_grad=True)
    loss = classwise_mmd(zs, torch.tensor([0, 0, 0]), torch.zeros(2, 2), torch.tensor([1, 1]))
    loss.backward()
    assert float(loss.detach()) == 0.0 and zs.grad is not None


def numpy_gaussian_mmd(a, b, scales) -> float:
    def k(x, y):
        d2 = ((x[:, None, :] - y[None, :, :]) ** 2).sum(-1)
        return sum(np.exp(-d2 / (2 * s)) for s in scales).mean()

    return k(a, a) + k(b, b) - 2 * k(a, b)


@pytest.mark.parametrize("scales", [DEFAULT_BANDWIDTHS, (0.5, 2.0)])
def test_gaussian_mmd_matches_numpy_biased_estimator(scales) -> None:
    rng = np.random.default_rng(4)
    a, b = rng.normal(size=(15, 3)), rng.normal(0.7, 1.3, size=(11, 3))
    got = float(gaussian_mmd(t(a), t(b), scales))
    assert got == pytest.approx(numpy_gaussian_mmd(a, b, scales), rel=1e-8, abs=1e-12)
    assert got > 0.0
    assert float(gaussian_mmd(t(a), t(a), scales)) == pytest.approx(0.0, abs=1e-9)


def test_gaussian_mmd_gradient_is_finite_at_zero_distance() -> None:
    z = torch.zeros(4, 3, requires_grad=True)
    gaussian_mmd(z, torch.ones(4, 3)).backward()
    assert torch.isfinite(z.grad).all()
