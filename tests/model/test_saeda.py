"""SAEDA end to end on small synthetic paired data (tiny images, a few epochs)."""

import functools
from pathlib import Path

import numpy as np
import pytest
import torch

from saeda_model import SAEDA, Method, ModelError
from saeda_model.methods.saeda import match_classes

pytestmark = pytest.mark.slow  # module fixtures train or start processes: not in the fast lane

K = 4  # classes
TINY = dict(max_epochs=2, head_max_epochs=5, bottleneck=8, seed=0)


def render(cy: np.ndarray, cx: np.ndarray, amp: np.ndarray, h: int, w: int) -> np.ndarray:
    """(N, h, w) images of one bump per sample at (cy, cx) in unit-square coordinates."""
    yy, xx = np.mgrid[0:h, 0:w]
    sy, sx = h / 8, w / 8  # bump width scales with the image, like the same scene seen by two sensors
    dy = (yy[None] - cy[:, None, None] * h) / (1.2 * sy)
    dx = (xx[None] - cx[:, None, None] * w) / (1.2 * sx)
    return amp[:, None, None] * np.exp(-0.5 * (dy**2 + dx**2))


def paired_problem(n_source: int, n_target: int, seed: int, noise: float = 0.6):
    """Source (1, 8, 8): a clean bump whose position is the class (a 2x2 grid), with
    jitter and random amplitude. Target (2, 6, 10): the same kind of scene seen by a
    different, noisy sensor (flipped, other aspect ratio, a second inverted channel,
    heavy Gaussian noise)."""
    rng = np.random.default_rng(seed)

    def scenes(n: int):
        y = rng.integers(0, K, n)
        cy = 0.19 + 0.375 * (y // 2) + rng.normal(0, 0.09, n)
        cx = 0.19 + 0.375 * (y % 2) + rng.normal(0, 0.09, n)
        return y, cy, cx, rng.uniform(0.6, 1.4, n)

    ys, cy, cx, amp = scenes(n_source)
    Xs = render(cy, cx, amp, 8, 8)[:, None] + rng.normal(0, 0.1, (n_source, 1, 8, 8))
    yt, cy, cx, amp = scenes(n_target)
    v = render(cy, cx, amp, 6, 10)
    Xt = np.stack([v[:, ::-1, :], 1 - v], axis=1) + rng.normal(0, noise, (n_target, 2, 6, 10))
    return Xs, ys, Xt, yt


def few_labels(yt: np.ndarray, per_class: int) -> tuple[np.ndarray, np.ndarray]:
    lab = np.concatenate([np.flatnonzero(yt == k)[:per_class] for k in range(K)])
    return lab, np.setdiff1d(np.arange(len(yt)), lab)


# The transfer claims hold for the mean over these seeds' fits; one fit's accuracy is not
# a property of the method (another CPU's round-off trains the same seed elsewhere).
SEEDS = (0, 1)
TRANSFER = dict(lr=1e-3, max_epochs=30, patience=10)


@functools.cache
def transfer_problem():
    """240 source windows, 5 labelled target windows per class and 380 unlabelled ones
    (the paper predicts those). Sizes below this made SAEDA's alignment unreliable in trials."""
    Xs, ys, Xt, yt = paired_problem(240, 400, seed=101)
    lab, rest = few_labels(yt, 5)
    return Xs, ys, Xt[lab], yt[lab], Xt[rest], yt[rest]


def nearest_source_centroid_accuracy(m: SAEDA, Xs, ys, Xt, yt) -> float:
    zs, zt = m.embed_source(Xs), m.embed_target(Xt)
    centroids = np.stack([zs[ys == k].mean(0) for k in range(K)])
    guess = ((zt[:, None, :] - centroids[None]) ** 2).sum(-1).argmin(1)
    return float(np.mean(guess == yt))


def transfer_scores(seed: int) -> dict[str, float]:
    """SAEDA at `seed` on the transfer problem, with its class-wise MMD (beta 0.25) and
    without it (beta 0, heads kept short: only its embedding is read): target accuracy,
    nearest-source-centroid accuracy, stage 2's source score. tools/calibrate_tests.py
    runs this over seeds and CPU kernels."""
    Xs, ys, Xl, yl, Xu, yu = transfer_problem()
    aligned = SAEDA(seed=seed, **TRANSFER).fit(Xs, ys, Xl, yl, X_target_unlabelled=Xu)
    plain = SAEDA(seed=seed, beta=0.0, head_max_epochs=5, **TRANSFER).fit(Xs, ys, Xl, yl, X_target_unlabelled=Xu)
    return {
        "accuracy": float(np.mean(aligned.predict(Xu) == yu)),
        "centroid_accuracy": nearest_source_centroid_accuracy(aligned, Xs, ys, Xu, yu),
        "centroid_accuracy_beta0": nearest_source_centroid_accuracy(plain, Xs, ys, Xu, yu),
        "head_source_score": float(aligned.history["head_source"]["score"]),
    }


@pytest.fixture(scope="module")
def transfer() -> dict[str, np.ndarray]:
    """Each metric of transfer_scores over SEEDS."""
    runs = [transfer_scores(seed) for seed in SEEDS]
    return {k: np.array([r[k] for r in runs]) for k in runs[0]}


def test_class_wise_mmd_lands_target_windows_next_to_their_class_source_centroid(transfer) -> None:
    """The transfer is the class-wise alignment, not only the fine-tuned head: unseen
    target windows sit nearest their own class's source centroid, and without the MMD
    (beta 0) they do not. Margin: `python tools/calibrate_tests.py saeda` (decisions.md,
    D-12) put the two seeds' gain at 0.48-0.51 on three CPU kernel sets, and no
    seed below 0.08; 0.15 still fails an MMD that does half its work."""
    gained = transfer["centroid_accuracy"].mean() - transfer["centroid_accuracy_beta0"].mean()
    assert gained > 0.15, transfer


def test_saeda_with_five_target_labels_per_class_beats_chance(transfer) -> None:
    """Chance is 0.25; the two seeds averaged 0.75-0.76 on three CPU kernel sets and no
    seed fell below 0.36 (one whose autoencoders stop on an early plateau). SAEDA is not
    asserted to beat TargetOnly here: over the calibration's seeds the difference spread
    from -0.15 to +0.27, no property of the method on this problem."""
    assert transfer["accuracy"].mean() > 1.0 / K + 0.15, transfer
    assert (transfer["head_source_score"] > 0.9).all(), transfer  # stage 2 must not under-fit the source (min 0.94)


def tiny_problem(seed: int = 0, ts=(2, 6, 10)):
    rng = np.random.default_rng(seed)
    ys, yt = rng.integers(0, 3, 30), np.repeat(np.arange(3), 3)
    Xs = rng.random((30, 1, 8, 8)) + ys[:, None, None, None]
    Xt = rng.random((9, *ts)) + yt[:, None, None, None]
    return Xs, ys, Xt, yt


@pytest.mark.parametrize("ts", [(2, 6, 10), (1, 4, 4), (3, 5, 9)])
@pytest.mark.parametrize("mmd", ["classwise", "global", "linear"])
def test_shapes_for_any_target_shape_and_mmd(ts, mmd) -> None:
    Xs, ys, Xt, yt = tiny_problem(ts=ts)
    m = SAEDA(mmd=mmd, **TINY).fit(Xs, ys, Xt, yt)
    assert m.predict(Xt).shape == (9,) and m.embed_target(Xt).shape == (9, 8)
    assert m.embed_source(Xs).shape == (30, 8)
    h = m.history
    assert {"autoencoders", "head_source", "head_target"} <= set(h) and len(h["autoencoders"]["train"]) >= 1


def test_same_seed_same_predictions() -> None:
    Xs, ys, Xt, yt = tiny_problem()
    a = SAEDA(**TINY).fit(Xs, ys, Xt, yt, X_target_unlabelled=Xt)
    b = SAEDA(**TINY).fit(Xs, ys, Xt, yt, X_target_unlabelled=Xt)
    assert np.array_equal(a.embed_target(Xt), b.embed_target(Xt))
    assert np.array_equal(a.predict(Xt), b.predict(Xt))
    c = SAEDA(**(TINY | {"seed": 1})).fit(Xs, ys, Xt, yt)
    assert not np.allclose(a.embed_target(Xt), c.embed_target(Xt))


def test_regression_groups_by_unique_values_and_returns_floats() -> None:
    Xs, ys, Xt, yt = tiny_problem()
    grit = np.array([59.5, 30.0, 23.1])
    m = SAEDA(task="regression", **TINY).fit(Xs, grit[ys], Xt, grit[yt])
    pred = m.predict(Xt)
    assert pred.dtype == np.float64 and pred.shape == (9,)
    assert m.history["autoencoders"]["matching"]["pairs"] == 30  # 3 grits, source side larger


def test_continuous_regression_targets_are_binned_for_the_class_wise_terms(tmp_path: Path) -> None:
    from saeda_model.methods.label_encoding import MAX_GROUPS

    Xs, ys, Xt, yt = tiny_problem()
    rng = np.random.default_rng(1)

    def roughness(y: np.ndarray) -> np.ndarray:  # every window its own value
        return 10.0 + 20.0 * y + rng.uniform(0, 5, len(y))

    m = SAEDA(task="regression", **TINY).fit(Xs, roughness(ys), Xt, roughness(yt))
    encoding = m.fitted.encoding
    assert len(encoding.levels) == len(encoding.edges) + 1 <= MAX_GROUPS  # bins, not one group per value
    assert m.history["autoencoders"]["matching"]["pairs"] > 0  # source and target rows share bins
    m.save(tmp_path / "r.pt")
    back = Method.from_checkpoint(torch.load(tmp_path / "r.pt", weights_only=True))
    assert back.fitted.encoding == encoding and np.array_equal(back.predict(Xt), m.predict(Xt))


def test_match_classes_pairs_every_class_in_both_domains() -> None:
    gs, gt = np.array([0, 0, 0, 1, 1, 2]), np.array([1, 0, 1, 1, 3])
    s, t, info = match_classes(gs, gt, np.random.default_rng(0))
    assert np.array_equal(gs[s], gt[t]) and np.all(np.diff(gs[s]) >= 0)  # paired, sorted by class
    assert np.array_equal(np.bincount(gs[s]), [3, 3])  # class 0: 3 vs 1 -> 3; class 1: 2 vs 3 -> 3
    assert set(np.flatnonzero(gs == 0)) == set(s[gs[s] == 0])  # the larger side is kept whole
    assert info["unpaired_groups"] == [2, 3]
    with pytest.raises(ModelError, match="share no class"):
        match_classes(np.array([0]), np.array([1]), np.random.default_rng(0))


def test_checkpoint_round_trip_with_weights_only(tmp_path: Path) -> None:
    Xs, ys, Xt, yt = tiny_problem()
    labels = np.array(["wood", "tiles", "carpet"])
    m = SAEDA(beta=0.5, bottleneck_activation="leaky_relu", **TINY).fit(Xs, labels[ys], Xt, labels[yt])
    m.save(tmp_path / "saeda.pt")
    doc = torch.load(tmp_path / "saeda.pt", weights_only=True)
    back = Method.from_checkpoint(doc)
    assert isinstance(back, SAEDA) and back.settings.beta == 0.5 and back.settings.bottleneck_activation == "leaky_relu"
    assert np.array_equal(back.predict(Xt), m.predict(Xt)) and back.predict(Xt).dtype.kind == "U"
    assert back.history["head_source"]["score"] == m.history["head_source"]["score"]


def test_bad_settings_are_refused() -> None:
    with pytest.raises(ModelError, match="mmd='kernel'"):
        SAEDA(mmd="kernel")
    with pytest.raises(ModelError, match="beta=-1"):
        SAEDA(beta=-1)
    with pytest.raises(ModelError, match="head_select='test'"):
        SAEDA(head_select="test")
    with pytest.raises(ModelError, match="bottleneck_activation='tanh'"):
        SAEDA(bottleneck_activation="tanh")


def test_head_select_target_stops_stage_three_on_the_labelled_target() -> None:
    """With head_select="target" stage 3 has no source split: its held-out rows are the
    labelled target windows, so the history's held-out curve is scored on those."""
    Xs, ys, Xt, yt = tiny_problem()
    m = SAEDA(head_select="target", **TINY).fit(Xs, ys, Xt, yt)
    h = m.history["head_source"]
    assert 0.0 <= h["target_score_before_finetune"] <= 1.0
    assert len(h["val"]) == h["epochs"] and h["val"] != h["train"]
