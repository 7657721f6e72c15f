"""saeda_model.adaptation_losses against plain numpy references on random data."""

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from saeda_model.adaptation_losses import (
    APE_BANDWIDTHS,
    adversarial_direction,
    ape_attraction,
    ape_exploration,
    ape_perturbation,
    conditional_entropy,
    coral,
    cosine_logits,
    dann_lambda,
    domain_accuracy,
    domain_bce,
    grad_reverse,
    prediction_divergence,
    row_entropy,
    unit_rows,
    vat_loss,
)
from saeda_model.losses import gaussian_mmd


def t(a) -> torch.Tensor:
    return torch.from_numpy(np.asarray(a, dtype=np.float64))


def np_softmax(a: np.ndarray) -> np.ndarray:
    e = np.exp(a - a.max(axis=1, keepdims=True))
    return e / e.sum(axis=1, keepdims=True)


def np_bce(logits: np.ndarray, label: float) -> float:
    p = 1 / (1 + np.exp(-logits))
    return float(-np.mean(label * np.log(p) + (1 - label) * np.log(1 - p)))


def test_coral_matches_the_papers_formula_in_numpy() -> None:
    rng = np.random.default_rng(0)
    zs, zt = rng.normal(size=(40, 6)), rng.normal(0, 2, size=(25, 6)) @ rng.normal(size=(6, 6))
    ref = np.sum((np.cov(zs, rowvar=False) - np.cov(zt, rowvar=False)) ** 2) / (4 * 6**2)
    assert float(coral(t(zs), t(zt))) == pytest.approx(ref, rel=1e-10)


def test_coral_ignores_a_mean_shift_but_not_a_scale_change() -> None:
    zs = np.random.default_rng(1).normal(size=(30, 4))
    assert float(coral(t(zs), t(zs + 5.0))) == pytest.approx(0.0, abs=1e-12)
    assert float(coral(t(zs), t(zs * 2.0))) > 0.01


def test_entropy_matches_numpy_and_is_maximal_for_uniform_rows() -> None:
    logits = np.random.default_rng(2).normal(0, 3, size=(12, 5))
    p = np_softmax(logits)
    ref = -(p * np.log(p)).sum(axis=1)
    np.testing.assert_allclose(row_entropy(t(logits)).numpy(), ref, rtol=1e-10)
    assert float(conditional_entropy(t(logits))) == pytest.approx(ref.mean(), rel=1e-10)
    assert float(conditional_entropy(torch.zeros(3, 5, dtype=torch.float64))) == pytest.approx(np.log(5))


@pytest.mark.slow
def test_gradient_reversal_is_identity_forward_and_minus_lambda_backward() -> None:
    x = t(np.random.default_rng(3).normal(size=(4, 3))).requires_grad_(True)
    upstream = t(np.random.default_rng(4).normal(size=(4, 3)))
    y = grad_reverse(x, 0.7)
    assert torch.equal(y, x)
    y.backward(upstream)
    np.testing.assert_allclose(x.grad.numpy(), -0.7 * upstream.numpy(), rtol=1e-12)


def test_dann_schedule_runs_from_0_to_almost_1() -> None:
    assert dann_lambda(0.0) == 0.0
    assert dann_lambda(1.0) == pytest.approx(2 / (1 + np.exp(-10)) - 1)
    assert dann_lambda(0.1) < dann_lambda(0.5) < dann_lambda(1.0) < 1.0


def test_domain_bce_matches_numpy_and_confusion_flips_the_labels() -> None:
    rng = np.random.default_rng(5)
    ls, lt = rng.normal(0, 2, (7, 1)), rng.normal(0, 2, (11, 1))
    ref = 0.5 * (np_bce(ls, 1.0) + np_bce(lt, 0.0))
    assert float(domain_bce(t(ls), t(lt))) == pytest.approx(ref, rel=1e-10)
    flipped = 0.5 * (np_bce(ls, 0.0) + np_bce(lt, 1.0))
    assert float(domain_bce(t(ls), t(lt), confuse=True)) == pytest.approx(flipped, rel=1e-10)


def test_one_logit_sigmoid_trains_where_a_one_logit_softmax_cannot() -> None:
    ls = t(np.random.default_rng(6).normal(size=(5, 1))).requires_grad_(True)
    lt = t(np.random.default_rng(7).normal(size=(5, 1))).requires_grad_(True)
    softmax_ce = F.cross_entropy(torch.cat([ls, lt]), torch.zeros(10, dtype=torch.long))
    softmax_ce.backward()
    assert float(softmax_ce.detach()) == 0.0 and float(ls.grad.abs().sum()) == 0.0  # constant: never trains
    ls.grad, lt.grad = None, None
    domain_bce(ls, lt).backward()
    assert float(ls.grad.abs().min()) > 0 and float(lt.grad.abs().min()) > 0


def test_domain_accuracy_counts_the_right_side_of_zero() -> None:
    assert domain_accuracy(torch.tensor([[1.0], [-1.0]]), torch.tensor([[-2.0], [-3.0], [0.5]])) == pytest.approx(3 / 5)


def test_prediction_divergence_is_kl_for_classes_and_squared_error_for_values() -> None:
    rng = np.random.default_rng(8)
    a, b = rng.normal(size=(6, 4)), rng.normal(size=(6, 4))
    p, q = np_softmax(a), np_softmax(b)
    ref = np.mean(np.sum(p * (np.log(p) - np.log(q)), axis=1))
    assert float(prediction_divergence(t(a), t(b))) == pytest.approx(ref, rel=1e-10)
    assert float(prediction_divergence(t(a), t(a))) == pytest.approx(0.0, abs=1e-12)
    ra, rb = rng.normal(size=(6, 1)), rng.normal(size=(6, 1))
    got = prediction_divergence(t(ra), t(rb), problem="regression")
    assert float(got) == pytest.approx(np.mean((ra - rb) ** 2), rel=1e-10)


def test_unit_rows_normalises_each_sample_over_all_its_dimensions() -> None:
    d = t(np.random.default_rng(9).normal(size=(3, 2, 4, 5)))
    np.testing.assert_allclose(unit_rows(d).flatten(1).norm(dim=1).numpy(), 1.0, rtol=1e-12)


def linear_model(seed: int):
    w = t(np.random.default_rng(seed).normal(0, 2, size=(12, 4)))
    return lambda x: x.flatten(1) @ w


def test_vat_direction_beats_random_directions() -> None:
    torch.manual_seed(0)
    fn, x = linear_model(10), t(np.random.default_rng(11).random((8, 3, 2, 2)))
    clean = fn(x)
    adv = adversarial_direction(fn, x, lambda out: prediction_divergence(clean, out), xi=1e-6)
    np.testing.assert_allclose(adv.flatten(1).norm(dim=1).numpy(), 1.0, rtol=1e-9)
    eps = 0.05
    adv_kl = float(prediction_divergence(clean, fn(x + eps * adv)))
    random_kl = [float(prediction_divergence(clean, fn(x + eps * unit_rows(torch.randn_like(x))))) for _ in range(20)]
    assert adv_kl > 2 * np.mean(random_kl)
    assert float(vat_loss(fn, x, eps)) == pytest.approx(adv_kl, rel=0.05)


def test_ape_perturbation_moves_toward_the_decision_boundary() -> None:
    torch.manual_seed(1)
    fn, x = linear_model(12), t(np.random.default_rng(13).random((8, 3, 2, 2)))
    r = adversarial_direction(fn, x, conditional_entropy, xi=1.0)
    assert float(row_entropy(fn(x + 0.1 * r)).mean()) > float(row_entropy(fn(x)).mean())
    assert float(ape_perturbation(fn, x, 0.1)) > 0


def test_cosine_logits_match_numpy() -> None:
    rng = np.random.default_rng(14)
    z, w = rng.normal(size=(5, 3)), rng.normal(size=(4, 3))
    ref = (z / np.linalg.norm(z, axis=1, keepdims=True)) @ (w / np.linalg.norm(w, axis=1, keepdims=True)).T / 0.05
    np.testing.assert_allclose(cosine_logits(t(z), t(w), 0.05).numpy(), ref, rtol=1e-10)


def test_ape_attraction_is_gaussian_mmd_of_normalised_features() -> None:
    rng = np.random.default_rng(15)
    a, b = rng.normal(size=(9, 4)), rng.normal(2, 1, size=(7, 4))
    na, nb = a / np.linalg.norm(a, axis=1, keepdims=True), b / np.linalg.norm(b, axis=1, keepdims=True)
    assert float(ape_attraction(t(a), t(b))) == pytest.approx(float(gaussian_mmd(t(na), t(nb), APE_BANDWIDTHS)), rel=1e-10)
    assert float(ape_attraction(t(a), t(a * 3.0))) == pytest.approx(0.0, abs=1e-10)  # scale-free


def test_ape_exploration_is_pseudo_label_ce_on_low_entropy_rows_only() -> None:
    logits = np.array([[8.0, 0.0, 0.0], [0.1, 0.0, 0.2], [0.0, 0.0, 9.0]])
    p = np_softmax(logits)
    ent = -(p * np.log(p)).sum(axis=1)
    mask = ent < 0.5
    assert mask.tolist() == [True, False, True]
    ce = -np.log(p[np.arange(3), p.argmax(axis=1)])
    assert float(ape_exploration(t(logits), 0.5)) == pytest.approx(ce[mask].sum() / (mask.sum() + 1e-5), rel=1e-10)
    assert float(ape_exploration(t(logits), 0.0)) == 0.0
