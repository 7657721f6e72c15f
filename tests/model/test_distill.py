"""Distill: cross-modal distillation over paired windows (small synthetic pairs)."""

from pathlib import Path

import numpy as np
import pytest
import torch
from test_saeda import K, render

from saeda_model import Distill, Method, ModelError, TargetOnly
from saeda_model.adaptation_losses import distillation_kl

SEEDS = (0,)  # the seed of the fits whose scores are asserted (tools/calibrate_tests.py reads it)
FAST = dict(max_epochs=40, patience=8, bottleneck=16)


def moments(n: int, seed: int, noise: float = 0.6):
    """The SAME n scenes seen by a clean sensor (1, 8, 8) and a noisy, flipped one (2, 6, 10)."""
    rng = np.random.default_rng(seed)
    y = rng.integers(0, K, n)
    cy = 0.19 + 0.375 * (y // 2) + rng.normal(0, 0.09, n)
    cx = 0.19 + 0.375 * (y % 2) + rng.normal(0, 0.09, n)
    amp = rng.uniform(0.6, 1.4, n)
    xs = render(cy, cx, amp, 8, 8)[:, None] + rng.normal(0, 0.1, (n, 1, 8, 8))
    v = render(cy, cx, amp, 6, 10)
    xt = np.stack([v[:, ::-1, :], 1 - v], axis=1) + rng.normal(0, noise, (n, 2, 6, 10))
    return xs, xt, y


def make_pairs():
    xs, xt, y = moments(400, seed=3)
    lab = np.concatenate([np.flatnonzero(y == k)[:5] for k in range(K)])
    rest = np.setdiff1d(np.arange(len(y)), lab)
    return xs, xt, y, lab, rest, moments(300, seed=4)


@pytest.fixture(scope="module")
def pairs():
    return make_pairs()


def pair_scores(seed: int) -> dict[str, float]:
    """Distill and TargetOnly at `seed` on the pairs: test accuracies, the student's
    agreement with its teacher, and the regression student's correlation with the truth;
    tools/calibrate_tests.py runs this over seeds and CPU kernels."""
    xs, xt, y, lab, rest, (_, xt_test, y_test) = make_pairs()
    m = Distill(seed=seed, **FAST).fit(xs, y, xt[lab], y[lab], xt[rest], X_source_paired=xs[rest])
    t = TargetOnly(seed=seed, **FAST).fit(xs, y, xt[lab], y[lab])
    roughness = np.array([59.5, 30.0, 23.1, 9.2])
    r = Distill(task="regression", seed=seed, **FAST).fit(xs, roughness[y], xt[lab], roughness[y[lab]], xt[rest], X_source_paired=xs[rest])
    return {
        "distill_accuracy": float(np.mean(m.predict(xt_test) == y_test)),
        "target_only_accuracy": float(np.mean(t.predict(xt_test) == y_test)),
        "teacher_agreement": float(m.history["student"]["teacher_agreement"]),
        "regression_correlation": float(np.corrcoef(r.predict(xt_test), roughness[y_test])[0, 1]),
    }


def test_distillation_kl_matches_the_formula():
    s, t = torch.randn(5, 3), torch.randn(5, 3)
    p, q = torch.softmax(t / 2, 1), torch.softmax(s / 2, 1)
    expected = 4 * (p * (p.log() - q.log())).sum(1).mean()
    assert torch.allclose(distillation_kl(s, t, 2.0), expected, atol=1e-6)
    assert float(distillation_kl(t, t, 3.0)) == pytest.approx(0.0, abs=1e-6)


@pytest.mark.slow
def test_pairs_carry_the_teacher_to_the_student_beyond_target_only(pairs):
    xs, xt, y, lab, rest, (_, xt_test, y_test) = pairs
    m = Distill(seed=0, **FAST).fit(xs, y, xt[lab], y[lab], xt[rest], X_source_paired=xs[rest])
    t = TargetOnly(seed=0, **FAST).fit(xs, y, xt[lab], y[lab])
    distill, target_only = np.mean(m.predict(xt_test) == y_test), np.mean(t.predict(xt_test) == y_test)
    print(f"Distill {distill:.3f} TargetOnly {target_only:.3f}")
    # `python tools/calibrate_tests.py distill` (10 seeds x 2 CPU kernel sets, decisions.md,
    # D-12): Distill 0.84-0.87, TargetOnly 0.24-0.70 (its seed 0 is one of its best),
    # teacher agreement 0.88-0.92. A Distill no better than every TargetOnly seen fails.
    assert distill > 0.75 and distill > target_only + 0.05
    assert m.history["student"]["teacher_agreement"] > 0.8


@pytest.mark.slow
def test_same_seed_same_predictions_and_checkpoint_round_trip(pairs, tmp_path: Path):
    xs, xt, y, lab, rest, (_, xt_test, _) = pairs
    small = dict(max_epochs=3, bottleneck=8)
    a = Distill(seed=1, **small).fit(xs, y, xt[lab], y[lab], xt[rest], X_source_paired=xs[rest])
    b = Distill(seed=1, **small).fit(xs, y, xt[lab], y[lab], xt[rest], X_source_paired=xs[rest])
    assert np.array_equal(a.predict(xt_test), b.predict(xt_test))
    a.save(tmp_path / "m.pt")
    again = Method.from_checkpoint(tmp_path / "m.pt")
    assert isinstance(again, Distill) and np.array_equal(again.embed_target(xt_test), a.embed_target(xt_test))


@pytest.mark.slow
def test_regression_student_follows_the_teacher_on_pairs(pairs):
    xs, xt, y, lab, rest, (_, xt_test, y_test) = pairs
    roughness = np.array([59.5, 30.0, 23.1, 9.2])
    m = Distill(task="regression", seed=0, **FAST).fit(xs, roughness[y], xt[lab], roughness[y[lab]], xt[rest], X_source_paired=xs[rest])
    pred = m.predict(xt_test)
    assert pred.dtype == np.float64 and np.corrcoef(pred, roughness[y_test])[0, 1] > 0.7  # calibrated: 0.81-0.84


def test_pairs_are_checked_and_needed(pairs):
    xs, xt, y, lab, rest, _ = pairs
    with pytest.raises(ModelError, match="needs paired windows"):
        Distill(seed=0, max_epochs=1).fit(xs, y, xt[lab], y[lab], xt[rest])
    with pytest.raises(ModelError, match="one source view per unlabelled target window"):
        Distill(seed=0).fit(xs, y, xt[lab], y[lab], xt[rest], X_source_paired=xs[rest][:-1])
    with pytest.raises(ModelError, match="same sensor, same shape"):
        Distill(seed=0).fit(xs, y, xt[lab], y[lab], xt[rest], X_source_paired=xt[rest])
    with pytest.raises(ModelError, match="temperature"):
        Distill(temperature=0)
    # a method that cannot use pairs ignores them
    t = TargetOnly(seed=0, max_epochs=2).fit(xs, y, xt[lab], y[lab], xt[rest], X_source_paired=xs[rest])
    assert len(t.predict(xt[:3])) == 3
