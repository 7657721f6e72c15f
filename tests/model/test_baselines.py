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

from saeda_model import Method, ModelError
from saeda_model.baselines import APE, CORAL, DANN, VADA, SourceOnly, TargetOnly

pytestmark = pytest.mark.slow  # module fixtures train or start processes: not in the fast lane

SEEDS = (0,)  # the seed of the fits whose scores are asserted (tools/calibrate_tests.py reads it)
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


def make_problem() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    (Xs, ks), (Xt, kt), (Xu, _), (Xe, ke) = (frames(rng, n, d) for n, d in ((120, "source"), (9, "t"), (90, "t"), (200, "t")))
    return dict(Xs=Xs, ys=CLASSES[ks], Xt=Xt, yt=CLASSES[kt], Xu=Xu, Xe=Xe, ye=CLASSES[ke])


@pytest.fixture(scope="module")
def problem() -> dict[str, np.ndarray]:
    return make_problem()


def fit_all(p: dict[str, np.ndarray], seed: int = 0) -> dict[str, tuple[Method, float]]:
    """Each method fitted once on the problem at `seed`, with its fit time in seconds."""
    out = {}
    for name, klass in METHODS.items():
        t0 = time.perf_counter()
        settings = SETTINGS | {"max_epochs": EPOCHS.get(name, SETTINGS["max_epochs"]), "seed": seed}
        model = klass(**settings).fit(p["Xs"], p["ys"], p["Xt"], p["yt"], p["Xu"])
        out[name] = (model, time.perf_counter() - t0)
    return out


@pytest.fixture(scope="module")
def fitted(problem) -> dict[str, tuple[Method, float]]:
    return fit_all(problem)


def method_scores(seed: int) -> dict[str, float]:
    """Each method's target accuracy at `seed`, SourceOnly's source score and DANN's
    discriminator terms; tools/calibrate_tests.py runs this over seeds and CPU kernels."""
    p = make_problem()
    fits = fit_all(p, seed)
    terms = fits["DANN"][0].history["adaptation"]["adaptation"]
    return {
        **{f"{name}_accuracy": accuracy(model, p) for name, (model, _) in fits.items()},
        "SourceOnly_source_score": float(fits["SourceOnly"][0].history["supervised"]["score"]),
        "DANN_domain_accuracy_swing": float(np.max(np.abs(np.array(terms["domain_accuracy"]) - 0.5))),
        "DANN_domain_bce_range": float(np.ptp(terms["domain_bce"])),
        **{f"{k.__name__}_regression_r2": regression_fit(k, seed)[2] for k in (APE, VADA)},
    }


def accuracy(model: Method, p: dict[str, np.ndarray]) -> float:
    return float(np.mean(model.predict(p["Xe"]) == p["ye"]))


# Each method's floor on its one seed, below the lowest of `python tools/calibrate_tests.py
# baselines` (10 seeds x 2 CPU kernel sets, docs/decisions.md, D-12): TargetOnly 0.995,
# CORAL 0.870, DANN 0.965, VADA 0.995, APE 0.555 (APE's perturbations now and then leave a
# class behind), and above chance (0.33).
MIN_ACCURACY = {"TargetOnly": 0.8, "CORAL": 0.7, "DANN": 0.8, "VADA": 0.8, "APE": 0.45}


@pytest.mark.parametrize("name", MIN_ACCURACY)
def test_method_beats_chance_on_the_target(name, fitted, problem) -> None:
    model, seconds = fitted[name]
    acc = accuracy(model, problem)
    print(f"{name}: target accuracy {acc:.3f}, fit {seconds:.2f} s")
    assert acc > MIN_ACCURACY[name], f"{name} target accuracy {acc:.3f} (chance 0.33)"
    assert model.predict(problem["Xe"]).dtype == problem["ye"].dtype


def test_source_only_has_nothing_to_transfer_across_rows_and_columns(fitted, problem) -> None:
    """The no-adaptation floor: a source model reading resized target frames cannot
    know that columns now carry the class; it is fitted and runs, far below the methods
    that see target labels (calibrated: 0.26-0.67 over seeds, where those reach >= 0.87
    but for APE's odd seed)."""
    model, _ = fitted["SourceOnly"]
    assert accuracy(model, problem) < 0.8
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


ROUGHNESS = np.array([59.5, 23.1, 9.2])


def regression_fit(klass: type[Method], seed: int = 0) -> tuple[Method, np.ndarray, float]:
    """`klass` fitted on a 3-grit regression version of the problem: the model, its
    predictions on 100 unseen target windows and their R^2."""
    rng = np.random.default_rng(1)
    (Xs, ks), (Xt, kt), (Xu, _), (Xe, ke) = (frames(rng, n, d) for n, d in ((90, "source"), (9, "t"), (60, "t"), (100, "t")))
    model = klass(**(SETTINGS | {"task": "regression", "seed": seed})).fit(Xs, ROUGHNESS[ks], Xt, ROUGHNESS[kt], Xu)
    pred, truth = model.predict(Xe), ROUGHNESS[ke]
    return model, pred, float(1 - np.sum((pred - truth) ** 2) / np.sum((truth - truth.mean()) ** 2))


# R^2 floors below the calibration's lowest (see MIN_ACCURACY): VADA 0.90; APE 0.16, its
# seeds spread from 0.16 to 1.00, so for APE the claim is only "better than the mean".
MIN_R2 = {APE: 0.0, VADA: 0.5}


@pytest.mark.parametrize("klass", [APE, VADA])
def test_regression_uses_the_methods_real_valued_paths(klass) -> None:
    """APE predicts the softmax-weighted grit roughness; VADA drops the entropy term."""
    model, pred, r2 = regression_fit(klass)
    assert pred.dtype == np.float64 and pred.shape == (100,)
    assert r2 > MIN_R2[klass], f"{klass.__name__} regression R^2 {r2:.3f}"
    if klass is VADA:
        assert "entropy_target" not in model.history["adaptation"]["adaptation"]
    else:
        assert pred.min() >= ROUGHNESS.min() - 1e-6 and pred.max() <= ROUGHNESS.max() + 1e-6


@pytest.mark.parametrize(
    "make",
    [lambda: CORAL(coral_weight=-1), lambda: DANN(domain_weight=-0.1), lambda: VADA(vat_eps=-1), lambda: APE(temperature=0)],
)
def test_bad_settings_are_one_line_model_errors(make) -> None:
    with pytest.raises(ModelError, match=r"must be|need|>= 0"):
        make()
