"""The shared training loop: how long an epoch is, so that fit time grows with the data."""

import numpy as np
import pytest
import torch

from saeda_model import SAEDA, TargetOnly
from saeda_model.training import TrainConfig, train


def steps_per_epoch(n_rows: int, **settings) -> int:
    net = torch.nn.Linear(3, 1)
    x, y = torch.randn(n_rows, 3), torch.randn(n_rows, 1)
    cfg = TrainConfig(max_epochs=2, patience=5, val_fraction=0.0, **settings)
    hist = train([net], lambda b, _: torch.nn.functional.mse_loss(net(b[0]), b[1]), [x, y], cfg, np.random.default_rng(0))
    assert hist["epochs"] == 2
    return hist["steps"] // 2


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


def test_stages_over_the_source_scale_with_it_and_label_budget_stages_do_not() -> None:
    """SAEDA's autoencoders over 20 source windows take 3 steps an epoch (600 steps in
    60 epochs made a 20-window fit take 45 s); the fine-tune on the labelled target
    windows and TargetOnly keep 10, because the label budget is small by design."""
    rng = np.random.default_rng(0)
    Xs, ys = rng.random((20, 1, 8, 8)), np.tile(np.arange(4), 5)
    Xt, yt = rng.random((8, 2, 6, 6)), np.tile(np.arange(4), 2)
    h = SAEDA(max_epochs=2, head_max_epochs=2, bottleneck=8, seed=0).fit(Xs, ys, Xt, yt).history
    assert h["autoencoders"]["steps"] == 2 * 3
    assert h["head_target"]["steps"] == 2 * 10
    t = TargetOnly(max_epochs=2, bottleneck=8, seed=0).fit(Xs, ys, Xt, yt).history
    assert t["supervised"]["steps"] == 2 * 10
