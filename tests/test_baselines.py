"""The baselines on a tiny heterogeneous paired problem: each beats chance, the DANN
discriminator trains, same seed gives the same predictions, checkpoints round-trip.

Source: (1, 8, 8) frames, the class is a bright pair of ROWS. Target: (2, 6, 7)
frames, the class is a bright pair of COLUMNS in channel 0 and a level in channel 1.
Three classes (chance 1/3), 120 source, 9 labelled and 90 unlabelled target frames.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from saeda_model.baselines import APE, CORAL, DANN, VADA, SourceOnly, TargetOnly
from saeda_model import Method, ModelError

pytestmark = pytest.mark.slow  # module fixtures train or start processes: not in the fast lane

CLASSES = np.array(["tiles", "carpet", "wet_tiles"])
SETTINGS = dict(bottleneck=16, max_epochs=12, patience=100, seed=0, batch_size=16)
METHODS = {m.__name__: m for m in (SourceOnly, TargetOnly, CORAL, DANN, VADA, APE)}
ADAPTIVE = ("CORAL", "DANN", "VADA", "APE")
# DANN's adversarial game slows its supervised fit (and its lambda ramps up with the
# share of max_epochs done): it needs about twice the epochs on this problem.
EPOCHS = {"DANN": 25}


def frames(rng: np.random.Generator, n: int, domain: str) -> tuple[np.ndarray, np.ndarray]:
    k = rng.integers(0, 3, n)
    shape = (1, 8, 8) if domain == "source" else (2, 6, 7)
    X = rng.normal(0, 0.6, (n, *shape))
    for i, c in enumerate(k):
        if domain == "source":
            X[i, 0, 2 * c : 2 * c + 2, :] += 2.0
        else:
            X[i, 0, :, 2 * c : 2 * c + 2] += 1.5
            X[i, 1] += 0.5 * c
    return X.astype(np.float32), k


@pytest.fixture(scope="module")
def problem() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    (Xs, ks), (Xt, kt), (Xu, _), (Xe, ke) = (frames(rng, n, d) for n, d in ((120, "source"), (9, "t"), (90, "t"), (200, "t")))
    return dict(Xs=Xs, ys=CLASSES[ks], Xt=Xt, yt=CLASSES[kt], Xu=Xu, Xe=Xe, ye=CLASSES[ke])


@pytest.fixture(scope="module")
def fitted(problem) -> dict[str, tuple[Method, float]]:
    """Each method fitted once on the problem, with its fit time in seconds."""
    p, out = problem, {}
    for name, klass in METHODS.items():
        t0 = time.perf_counter()
        settings = SETTINGS | {"max_epochs": EPOCHS.get(name, SETTINGS["max_epochs"])}
        model = klass(**settings).fit(p["Xs"], p["ys"], p["Xt"], p["yt"], p["Xu"])
        out[name] = (model, time.perf_counter() - t0)
    return out


def accuracy(model: Method, p: dict[str, np.ndarray]) -> float:
    return float(np.mean(model.predict(p["Xe"]) == p["ye"]))


@pytest.mark.parametrize("name", [n for n in METHODS if n != "SourceOnly"])
def test_method_beats_chance_on_the_target(name, fitted, problem) -> None:
    model, seconds = fitted[name]
    acc = accuracy(model, problem)
    print(f"{name}: target accuracy {acc:.3f}, fit {seconds:.2f} s")
    assert acc > 0.7, f"{name} target accuracy {acc:.3f} (chance 0.33)"
    assert model.predict(problem["Xe"]).dtype == problem["ye"].dtype


def test_source_only_has_nothing_to_transfer_across_rows_and_columns(fitted, problem) -> None:
    """The no-adaptation floor: a source model reading resized target frames cannot
    know that columns now carry the class; it is fitted and runs, near chance."""
    model, _ = fitted["SourceOnly"]
    assert accuracy(model, problem) < 0.6
    assert model.history["supervised"]["score"] > 0.9  # it did learn the source


@pytest.mark.parametrize("name", ADAPTIVE)
def test_embeddings_live_in_the_shared_bottleneck(name, fitted, problem) -> None:
    model, _ = fitted[name]
    zt, zs = model.embed_target(problem["Xe"]), model.embed_source(problem["Xs"])
    assert zt.shape == (200, 16) and zs.shape == (120, 16)
    hist = model.history["adaptation"]
    epochs = EPOCHS.get(name, SETTINGS["max_epochs"])
    assert hist["epochs"] == epochs
    assert all(len(v) == epochs for v in hist["adaptation"].values())


def test_dann_discriminator_actually_trains(fitted) -> None:
    terms = fitted["DANN"][0].history["adaptation"]["adaptation"]
    acc, bce = np.array(terms["domain_accuracy"]), np.array(terms["domain_bce"])
    assert np.max(np.abs(acc - 0.5)) > 0.1, f"domain accuracy per epoch {acc}"
    assert np.ptp(bce) > 0.02, f"domain BCE per epoch {bce}"  # a one-logit softmax: exactly 0 throughout
    lam = np.array(terms["lambda"])
    assert lam[0] < lam[-1] < 1.0  # 2 / (1 + exp(-10 p)) - 1 rising with progress


def test_vada_discriminator_and_terms_are_logged(fitted) -> None:
    terms = fitted["VADA"][0].history["adaptation"]["adaptation"]
    assert {"domain_bce", "confusion", "vat_source", "vat_target", "entropy_target"} <= set(terms)
    assert np.ptp(terms["domain_bce"]) > 0.01 and min(terms["vat_source"]) > 0


def test_same_seed_same_predictions_other_seed_other_weights(fitted, problem) -> None:
    p, (first, _) = problem, fitted["APE"]  # APE draws random perturbation directions
    again = APE(**SETTINGS).fit(p["Xs"], p["ys"], p["Xt"], p["yt"], p["Xu"])
    np.testing.assert_array_equal(again.embed_target(p["Xe"]), first.embed_target(p["Xe"]))
    np.testing.assert_array_equal(again.predict(p["Xe"]), first.predict(p["Xe"]))
    other = CORAL(**(SETTINGS | {"seed": 1})).fit(p["Xs"], p["ys"], p["Xt"], p["yt"], p["Xu"])
    assert not np.allclose(other.embed_target(p["Xe"]), fitted["CORAL"][0].embed_target(p["Xe"]))


@pytest.mark.parametrize("name", ADAPTIVE)
def test_checkpoint_round_trip_gives_identical_outputs(name, fitted, problem, tmp_path) -> None:
    model = fitted[name][0]
    model.save(tmp_path / "m.pt")
    back = Method.from_checkpoint(tmp_path / "m.pt")
    assert type(back) is type(model) and back.settings == model.settings
    np.testing.assert_array_equal(back.embed_target(problem["Xe"]), model.embed_target(problem["Xe"]))
    np.testing.assert_array_equal(back.predict(problem["Xe"]), model.predict(problem["Xe"]))


def test_without_unlabelled_windows_the_labelled_target_stands_in(problem) -> None:
    p = problem
    model = CORAL(**(SETTINGS | {"max_epochs": 3})).fit(p["Xs"], p["ys"], p["Xt"], p["yt"])
    assert len(model.history["adaptation"]["adaptation"]["coral"]) == 3
    assert model.predict(p["Xe"]).shape == (200,)


@pytest.mark.parametrize("klass", [APE, VADA])
def test_regression_uses_the_methods_real_valued_paths(klass) -> None:
    """APE predicts the softmax-weighted grit roughness; VADA drops the entropy term."""
    rng = np.random.default_rng(1)
    roughness = np.array([59.5, 23.1, 9.2])
    (Xs, ks), (Xt, kt), (Xu, _), (Xe, ke) = (frames(rng, n, d) for n, d in ((90, "source"), (9, "t"), (60, "t"), (100, "t")))
    model = klass(**(SETTINGS | {"task": "regression"})).fit(Xs, roughness[ks], Xt, roughness[kt], Xu)
    pred = model.predict(Xe)
    assert pred.dtype == np.float64 and pred.shape == (100,)
    r2 = 1 - np.sum((pred - roughness[ke]) ** 2) / np.sum((roughness[ke] - roughness[ke].mean()) ** 2)
    assert r2 > 0.5, f"{klass.__name__} regression R^2 {r2:.3f}"
    if klass is VADA:
        assert "entropy_target" not in model.history["adaptation"]["adaptation"]
    else:
        assert pred.min() >= roughness.min() - 1e-6 and pred.max() <= roughness.max() + 1e-6


@pytest.mark.parametrize(
    "make",
    [lambda: CORAL(coral_weight=-1), lambda: DANN(domain_weight=-0.1), lambda: VADA(vat_eps=-1), lambda: APE(temperature=0)],
)
def test_bad_settings_are_one_line_model_errors(make) -> None:
    with pytest.raises(ModelError, match=r"must be|need|>= 0"):
        make()
