"""The shared training loop: how long an epoch is, and how long a stage trains: patience
and the epoch cap count optimiser steps too, so small data trains to a plateau."""

import numpy as np
import pytest
import torch

from saeda_model import SAEDA, TargetOnly
from saeda_model.training import TrainConfig, train


def fit_line(n_rows: int, loss: str = "mse", **settings) -> dict:
    """History of a linear fit on n_rows random rows (no held-out split: the training loss
    decides); loss "flat" never improves, "falling" improves at every epoch."""
    net = torch.nn.Linear(3, 1)
    x, y = torch.randn(n_rows, 3), torch.randn(n_rows, 1)
    epochs = [0]

    def mse(b, training):
        return torch.nn.functional.mse_loss(net(b[0]), b[1])

    def scripted(b, training):  # the loss a stage reports, with a gradient to step on
        value = 1.0 if loss == "flat" else 1.0 / (1 + epochs[0])
        return mse(b, training) * 0 + value

    cfg = TrainConfig(val_fraction=0.0, **({"max_epochs": 2, "patience": 5} | settings))
    on_epoch = lambda epoch: epochs.__setitem__(0, epoch)  # noqa: E731
    return train([net], mse if loss == "mse" else scripted, [x, y], cfg, np.random.default_rng(0), on_epoch=on_epoch)


def steps_per_epoch(n_rows: int, **settings) -> int:
    hist = fit_line(n_rows, **settings)
    return hist["steps"] // hist["epochs"]


@pytest.mark.parametrize(
    ("n_rows", "settings", "expected"),
    [
        (20, {}, 3),  # tiny data: the rows repeat at most max_repeats times, not up to min_steps
        (20, {"max_repeats": None}, 10),  # the label budget: min_steps steps however few the rows
        (64, {}, 6),  # 2 steps a pass, 3 passes
        (200, {}, 13),  # 2 passes (400 rows in batches of 32) reach min_steps
        (500, {}, 16),  # one pass is more than min_steps
    ],
)
def test_an_epoch_is_one_pass_or_min_steps_with_repeats_bounded(n_rows, settings, expected) -> None:
    assert steps_per_epoch(n_rows, **settings) == expected


def test_bad_repeat_bound_is_refused() -> None:
    with pytest.raises(ValueError, match="max_repeats=0"):
        TrainConfig(max_repeats=0)


@pytest.mark.parametrize("n_rows", [20, 64])
def test_a_small_stage_waits_patience_times_min_steps_steps_on_a_plateau(n_rows) -> None:
    """Epochs of 3 (20 rows) or 6 (64 rows) steps: 5 epochs of patience were 15 or 30
    steps, a plateau of noise on small data; it waits 5 x 10 steps, as a large stage's
    epochs of 10+ steps give it."""
    hist = fit_line(n_rows, loss="flat", max_epochs=1000, patience=5)
    assert hist["stopped"] == "converged" and hist["best_epoch"] == 1
    waited = hist["steps"] - hist["steps"] // hist["epochs"] * hist["best_epoch"]
    assert 5 * 10 <= waited < 5 * 10 + hist["steps"] // hist["epochs"], hist["steps"]


@pytest.mark.parametrize("n_rows", [20, 64])
def test_a_small_stage_is_capped_at_max_epochs_times_min_steps_steps(n_rows) -> None:
    hist = fit_line(n_rows, loss="falling", max_epochs=4, patience=2)
    assert hist["stopped"] == "max_epochs" and hist["epochs"] == hist["max_epochs"] > 4
    assert 4 * 10 <= hist["steps"] < 4 * 10 + hist["steps"] // hist["epochs"]


@pytest.mark.parametrize("n_rows", [97, 200, 500])
def test_a_stage_of_97_rows_or_more_counts_epochs_as_before(n_rows) -> None:
    """Its epochs are 10 steps or more, so the step counts add nothing: the README's fits
    (150+ rows a stage) train as they did."""
    flat = fit_line(n_rows, loss="flat", max_epochs=1000, patience=5)
    falling = fit_line(n_rows, loss="falling", max_epochs=4, patience=2)
    assert (flat["epochs"], flat["patience"], falling["epochs"], falling["max_epochs"]) == (1 + 5, 5, 4, 4)


def test_stages_over_the_source_check_small_data_often_and_label_budget_stages_do_not() -> None:
    """SAEDA's autoencoders over 20 source windows take 3 steps an epoch, the cap of 2
    epochs still gives them 2 x 10 steps; the fine-tune on the labelled target windows
    and TargetOnly take 10 a epoch (max_repeats None), as the label budget is small by design."""
    rng = np.random.default_rng(0)
    Xs, ys = rng.random((20, 1, 8, 8)), np.tile(np.arange(4), 5)
    Xt, yt = rng.random((8, 2, 6, 6)), np.tile(np.arange(4), 2)
    h = SAEDA(max_epochs=2, head_max_epochs=2, bottleneck=8, seed=0).fit(Xs, ys, Xt, yt).history
    assert h["autoencoders"]["steps"] // h["autoencoders"]["epochs"] == 3 and h["autoencoders"]["steps"] >= 2 * 10
    assert h["head_target"]["steps"] == h["head_target"]["epochs"] * 10 <= 2 * 10
    t = TargetOnly(max_epochs=2, bottleneck=8, seed=0).fit(Xs, ys, Xt, yt).history
    assert t["supervised"]["steps"] == t["supervised"]["epochs"] * 10 <= 2 * 10
