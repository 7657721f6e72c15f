"""The shared training loop: how long an epoch is, so that a stage over small data still
trains to a plateau of its held-out loss."""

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

    cfg = TrainConfig(val_fraction=0.0, **({"max_epochs": 2, "patience": 5} | settings))  # no held-out rows

    def on_epoch(epoch):
        epochs[0] = epoch

    return train([net], mse if loss == "mse" else scripted, [x, y], cfg, np.random.default_rng(0), on_epoch=on_epoch)


def steps_per_epoch(n_rows: int) -> int:
    hist = fit_line(n_rows)
    return hist["steps"] // hist["epochs"]


@pytest.mark.parametrize(
    ("n_rows", "expected"),
    [
        (20, 10),  # tiny data: the rows repeat until min_steps steps (the same 10 as for the label budget)
        (64, 10),  # 2 steps a pass, 5 passes
        (200, 13),  # 2 passes (400 rows in batches of 32) reach min_steps
        (500, 16),  # one pass is more than min_steps
    ],
)
def test_an_epoch_is_one_pass_or_min_steps(n_rows, expected) -> None:
    assert steps_per_epoch(n_rows) == expected


@pytest.mark.parametrize("n_rows", [20, 64])
def test_a_small_stage_waits_patience_times_min_steps_steps_on_a_plateau(n_rows) -> None:
    """With the repeats bounded (3 until 2026-12-18) 20 rows made epochs of 3 steps and 5
    epochs of patience 15 steps, a plateau of noise on small data: it waits 5 x 10."""
    hist = fit_line(n_rows, loss="flat", max_epochs=1000, patience=5)
    assert hist["stopped"] == "converged" and hist["best_epoch"] == 1
    assert hist["steps"] - hist["steps"] // hist["epochs"] == 5 * 10


@pytest.mark.parametrize("n_rows", [20, 64])
def test_a_small_stage_is_capped_at_max_epochs_times_min_steps_steps(n_rows) -> None:
    hist = fit_line(n_rows, loss="falling", max_epochs=4, patience=2)
    assert (hist["stopped"], hist["epochs"], hist["steps"]) == ("max_epochs", 4, 4 * 10)


def test_every_stage_of_a_small_fit_takes_min_steps_an_epoch() -> None:
    """SAEDA's autoencoders over 20 source windows, its fine-tune on the labelled target
    windows and TargetOnly: 10 steps an epoch each."""
    rng = np.random.default_rng(0)
    Xs, ys = rng.random((20, 1, 8, 8)), np.tile(np.arange(4), 5)
    Xt, yt = rng.random((8, 2, 6, 6)), np.tile(np.arange(4), 2)
    h = SAEDA(max_epochs=2, head_max_epochs=2, bottleneck=8, seed=0).fit(Xs, ys, Xt, yt).history
    assert h["autoencoders"]["steps"] == 2 * 10 and h["head_target"]["steps"] == 2 * 10
    t = TargetOnly(max_epochs=2, bottleneck=8, seed=0).fit(Xs, ys, Xt, yt).history
    assert t["supervised"]["steps"] == 2 * 10
