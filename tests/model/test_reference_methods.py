"""SourceOnly, TargetOnly and Fusion: the common API, shapes, labels, checkpoints."""

from pathlib import Path

import numpy as np
import pytest
import torch

from saeda_model import Fusion, Method, Model, ModelError, SourceOnly, TargetOnly
from saeda_model.methods.checkpoint import CHECKPOINT_FORMAT
from saeda_model.methods.label_encoding import LabelEncoding

TINY = dict(max_epochs=3, bottleneck=8, seed=0)


def toy(n: int, shape: tuple[int, int, int], seed: int, labels=("tile", "wood", "carpet")):
    """Images whose mean brightness says the class, in raw sensor units (not [0, 1])."""
    rng = np.random.default_rng(seed)
    code = rng.integers(0, len(labels), n)
    X = rng.normal(0, 1, (n, *shape)) + 3.0 * code[:, None, None, None]
    return 50.0 + 20.0 * X, np.asarray(labels)[code]


@pytest.mark.parametrize("cls", [SourceOnly, TargetOnly])
def test_one_domain_methods_keep_label_kind_and_shapes(cls) -> None:
    Xs, ys = toy(60, (1, 8, 8), 0)
    Xt, yt = toy(24, (2, 6, 10), 1)
    m = cls(**TINY).fit(Xs, ys, Xt, yt)
    pred = m.predict(Xt)
    assert pred.shape == (24,) and set(pred) <= {"tile", "wood", "carpet"}
    assert m.embed_target(Xt).shape == (24, 8)
    assert m.history["supervised"]["epochs"] >= 1 and len(m.history["supervised"]["val"]) >= 1


@pytest.mark.slow
def test_target_only_learns_the_target_and_source_only_transfers_by_resizing() -> None:
    Xs, ys = toy(90, (1, 8, 8), 0)
    Xt, yt = toy(60, (1, 5, 12), 1)
    target = TargetOnly(max_epochs=40, bottleneck=8, seed=0).fit(Xs, ys, Xt, yt)
    assert np.mean(target.predict(Xt) == yt) > 0.9
    # Same brightness code in both domains: resizing into the source model works here.
    source = SourceOnly(max_epochs=40, bottleneck=8, seed=0).fit(Xs, ys, Xt[:3], yt[:3])
    assert np.mean(source.predict(Xt) == yt) > 0.6


def test_same_seed_same_predictions_other_seed_other_weights() -> None:
    Xs, ys = toy(40, (1, 6, 6), 0)
    Xt, yt = toy(20, (2, 4, 7), 1)
    a = TargetOnly(**TINY).fit(Xs, ys, Xt, yt).embed_target(Xt)
    b = TargetOnly(**TINY).fit(Xs, ys, Xt, yt).embed_target(Xt)
    c = TargetOnly(**(TINY | {"seed": 1})).fit(Xs, ys, Xt, yt).embed_target(Xt)
    assert np.array_equal(a, b) and not np.allclose(a, c)


@pytest.mark.slow
def test_regression_targets_are_standardised_and_returned_in_label_units() -> None:
    rng = np.random.default_rng(0)
    grit = rng.choice([59.5, 30.0, 23.1, 15.1, 9.2], 80)
    X = rng.normal(0, 0.2, (80, 1, 6, 6)) + grit[:, None, None, None] / 60.0
    m = TargetOnly(task="regression", max_epochs=60, bottleneck=8, seed=0).fit(X, grit, X, grit)
    pred = m.predict(X)
    assert pred.dtype == np.float64 and pred.shape == (80,)
    assert np.corrcoef(pred, grit)[0, 1] > 0.8 and abs(pred.mean() - grit.mean()) < 5.0
    encoding = m.fitted.encoding
    assert encoding.mean == pytest.approx(grit.mean()) and encoding.std == pytest.approx(grit.std())


@pytest.mark.slow
def test_fusion_uses_both_sensors_and_round_trips(tmp_path: Path) -> None:
    Xa, y = toy(60, (1, 8, 8), 0)
    Xb = toy(60, (2, 6, 10), 5)[0] + 0.0
    m = Fusion(max_epochs=20, bottleneck=8, seed=0).fit(Xa, y, Xb)
    assert np.mean(m.predict(Xa, Xb) == y) > 0.8
    assert m.embed(Xa, Xb).shape == (60, 16)
    m.save(tmp_path / "fusion.pt")
    back = Model.from_checkpoint(tmp_path / "fusion.pt")
    assert isinstance(back, Fusion) and np.array_equal(back.predict(Xa, Xb), m.predict(Xa, Xb))
    with pytest.raises(ModelError, match="'Fusion', which is no Method"):
        Method.from_checkpoint(tmp_path / "fusion.pt")  # a sibling of Method, not one
    with pytest.raises(ModelError, match="X_b has 5 windows"):
        Fusion(**TINY).fit(Xa, y, Xb[:5])
    with pytest.raises(ModelError, match="X_b has 5 windows, X_a 60"):
        m.predict(Xa, Xb[:5])


def test_checkpoint_loads_with_weights_only_and_predicts_the_same(tmp_path: Path) -> None:
    Xs, ys = toy(40, (1, 6, 6), 0, labels=(3, 7))
    Xt, yt = toy(20, (2, 4, 7), 1, labels=(3, 7))
    m = SourceOnly(**TINY).fit(Xs, ys, Xt, yt)
    path = tmp_path / "m.pt"
    m.save(path)
    doc = torch.load(path, weights_only=True)
    assert doc["format"] == CHECKPOINT_FORMAT and doc["method"] == "SourceOnly"
    assert all(isinstance(v, torch.Tensor) for v in doc["weights"].values())
    back = SourceOnly.from_checkpoint(path)
    assert back.settings == m.settings and np.array_equal(back.predict(Xt), m.predict(Xt))
    assert back.predict(Xt).dtype.kind == "i"  # int labels come back as ints
    with pytest.raises(ModelError, match="method 'SourceOnly'"):
        TargetOnly.from_checkpoint(path)


def test_bad_inputs_name_the_argument() -> None:
    Xs, ys = toy(20, (1, 6, 6), 0)
    with pytest.raises(ModelError, match=r"X_target_labelled has shape \(5, 1, 3, 6\)"):
        TargetOnly(**TINY).fit(Xs, ys, np.zeros((5, 1, 3, 6)), ys[:5])
    with pytest.raises(ModelError, match="y_source has 19 labels for 20 images"):
        TargetOnly(**TINY).fit(Xs, ys[:19], Xs, ys)
    m = TargetOnly(**TINY).fit(Xs, ys, Xs, ys)
    with pytest.raises(ModelError, match=r"trained on \(1, 6, 6\)"):
        m.predict(np.zeros((2, 1, 6, 7)))
    with pytest.raises(ModelError, match="not fitted"):
        TargetOnly(**TINY).predict(Xs)
    with pytest.raises(ModelError, match="task='ranking'"):
        TargetOnly(task="ranking")
    with pytest.raises(ModelError, match="label 'marble'"):
        LabelEncoding.fit("classification", ys).encode(np.array(["marble"]))
