"""Active selection for a label budget: each strategy's mechanism on tiny arrays, the
rounds driver, and `select_for_budget` (the `saeda.label_budget` entry point) on a tiny dataset."""

from __future__ import annotations

import numpy as np
import pytest

from saeda_collect.errors import SaedaError
from saeda_model.selection import strategies as s

NONE = np.zeros(12, bool)  # nothing labelled in a pool of 12


def blobs(sizes=(30, 20, 10), seed=0):
    """Three well-apart 2-D clusters of the given sizes, each a tight core of 5 points (its
    first rows: the typical ones) in a wider cloud; returns the points, each one's cluster
    and whether it is in a core."""
    rng = np.random.default_rng(seed)
    centres = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    points = np.concatenate(
        [c + rng.normal(0, 1.0, (n, 2)) * np.where(np.arange(n) < 5, 0.05, 1.0)[:, None] for c, n in zip(centres, sizes, strict=True)]
    )
    core = np.concatenate([np.arange(n) < 5 for n in sizes])
    return points, np.repeat(np.arange(3), sizes), core


def test_margin_picks_the_windows_nearest_the_decision_boundary():
    gap = np.array([0.9, 0.05, 0.6, 0.01, 0.4, 0.3, 0.8, 0.02, 0.7, 0.5, 0.2, 0.95])
    proba = np.stack([(1 + gap) / 2, (1 - gap) / 2], axis=1)
    rows, scores = s.pick_margin(proba, NONE, 3)
    assert rows.tolist() == [3, 7, 1]
    np.testing.assert_allclose(scores, [0.01, 0.02, 0.05])


def test_margin_skips_labelled_windows_and_windows_overlapping_a_pick():
    gap = np.linspace(0.0, 1.0, 12)
    proba = np.stack([(1 + gap) / 2, (1 - gap) / 2], axis=1)
    labelled = NONE.copy()
    labelled[0] = True
    # windows 1 and 2 share frames (one session, starts 3 s apart with 5 s windows)
    overlaps = s.Overlaps(np.arange(12) * (np.arange(12) > 2), np.array([0, 0, 3] + [0] * 9, float), 5.0)
    rows, _ = s.pick_margin(proba, labelled, 3, overlaps)
    assert rows.tolist() == [1, 3, 4]


def test_overlapping_windows_fill_the_picks_when_nothing_else_is_left():
    overlaps = s.Overlaps(np.zeros(3, int), np.array([0.0, 3.0, 6.0]), 5.0)
    rows, _ = s.top_scoring(np.array([3.0, 2.0, 1.0]), np.zeros(3, bool), 3, overlaps)
    assert rows.tolist() == [0, 2, 1]


def test_disagreement_picks_where_teacher_and_student_differ():
    teacher = np.tile([0.8, 0.1, 0.1], (12, 1))
    student = teacher.copy()
    student[4] = [0.1, 0.8, 0.1]  # disagrees on the class
    student[9] = [0.4, 0.3, 0.3]  # agrees on the class, less sure
    rows, scores = s.pick_disagreement(teacher, student, NONE, 2)
    assert rows.tolist() == [4, 9]
    assert scores[0] > scores[1] > 0


def test_disagreement_refuses_probabilities_of_other_shapes():
    with pytest.raises(ValueError, match="same rows, same classes"):
        s.pick_disagreement(np.ones((4, 3)) / 3, np.ones((4, 2)) / 2, np.zeros(4, bool), 1)


@pytest.mark.slow  # scikit-activeml's import alone takes seconds
def test_typiclust_picks_the_typical_window_of_each_cluster():
    z, cluster, core = blobs()
    rows, _ = s.pick_typiclust(z, np.zeros(len(z), bool), 3, seed=0)
    assert sorted(cluster[rows].tolist()) == [0, 1, 2]
    assert core[rows].all()


@pytest.mark.slow  # scikit-activeml's import alone takes seconds
def test_typiclust_and_probcover_leave_covered_clusters_alone():
    z, cluster, _ = blobs()
    labelled = np.zeros(len(z), bool)
    labelled[5] = True  # cluster 0 is covered
    for rows in (s.pick_typiclust(z, labelled, 2, seed=0)[0], s.pick_probcover(z / 10, labelled, 2, seed=0, n_classes=3)[0]):
        assert sorted(cluster[rows].tolist()) == [1, 2]


@pytest.mark.slow  # scikit-activeml's import alone takes seconds
def test_probcover_covers_the_largest_clusters_first():
    z, cluster, _ = blobs((30, 20, 10))
    rows, covered = s.pick_probcover(z / 10, np.zeros(len(z), bool), 3, seed=0, n_classes=3)
    assert cluster[rows].tolist() == [0, 1, 2]
    assert covered[0] > covered[1] > covered[2]


@pytest.mark.slow  # scikit-activeml's import alone takes seconds
def test_probcover_on_a_pool_over_its_bound_covers_a_sample_and_keeps_the_labelled(monkeypatch):
    z, cluster, _ = blobs((40, 40, 40))
    monkeypatch.setattr(s, "MAX_COVER_POOL", 50)
    seen, query = [], s._query
    monkeypatch.setattr(s, "_query", lambda strategy, zz, lab, k: seen.append(len(zz)) or query(strategy, zz, lab, k))
    labelled = np.zeros(len(z), bool)
    labelled[:3] = True  # cluster 0 covered
    rows, _ = s.pick_probcover(z / 10, labelled, 2, seed=0, n_classes=3)
    assert seen == [50]  # the distances ProbCover holds are of 50 windows, not 120
    assert not labelled[rows].any() and sorted(cluster[rows].tolist()) == [1, 2]


@pytest.mark.slow  # scikit-activeml's import alone takes seconds
def test_strategies_are_deterministic_per_seed():
    z, _, _ = blobs((40, 40, 40))
    none = np.zeros(len(z), bool)
    a, b, c = (s.pick_random(none, 5, np.random.default_rng(seed))[0] for seed in (1, 1, 2))
    assert a.tolist() == b.tolist() != c.tolist()
    for pick in (lambda seed: s.pick_typiclust(z, none, 4, seed), lambda seed: s.pick_probcover(z / 10, none, 4, seed, 3)):
        assert pick(3)[0].tolist() == pick(3)[0].tolist()


def test_a_pick_count_outside_the_unlabelled_windows_is_refused():
    with pytest.raises(ValueError, match="k=13"):
        s.pick_random(NONE, 13, np.random.default_rng(0))
    with pytest.raises(ValueError, match="k=0"):
        s.pick_margin(np.ones((12, 2)) / 2, NONE, 0)


def test_the_embedding_is_unit_vectors_of_the_principal_components():
    images = np.random.default_rng(0).normal(size=(50, 3, 4, 4))
    z = s.embedding(images, dims=5)
    assert z.shape == (50, 5)
    np.testing.assert_allclose(np.linalg.norm(z, axis=1), 1.0)


# ---- models, rounds and the entry point (they train or decode: slow) ---------------------

FAST = dict(max_epochs=30, bottleneck=8)


def tiny_pool(n: int = 60):
    from test_distill import moments

    from saeda_model.selection.rounds import Pool

    lidar, radar, y = moments(n, seed=5)
    overlaps = s.Overlaps(np.arange(n), np.zeros(n), 5.0)  # every window its own moment
    return Pool(lidar, radar, overlaps, n_classes=4), y


@pytest.mark.slow
def test_predict_proba_gives_class_probabilities_in_the_order_of_classes_():
    from saeda_model import ModelError, TargetOnly

    pool, y = tiny_pool()
    m = TargetOnly(seed=0, **FAST).fit(pool.student, y, pool.student, y)
    proba = m.predict_proba(pool.student)
    assert proba.shape == (len(y), 4)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0)
    assert (m.classes_[proba.argmax(axis=1)] == m.predict(pool.student)).all()
    r = TargetOnly(task="regression", seed=0, max_epochs=1, bottleneck=8).fit(pool.student, y * 1.0, pool.student, y * 1.0)
    with pytest.raises(ModelError, match="predict_proba"):
        r.predict_proba(pool.student)


@pytest.mark.slow
def test_rounds_start_cold_then_follow_the_model_and_never_pick_twice():
    from saeda_model.selection.rounds import STRATEGIES, Fits, Round, select_rounds

    pool, y = tiny_pool()
    fits = Fits(pool, seed=0, settings=dict(FAST, val_fraction=0.0))
    asked: list[list[int]] = []

    def oracle(rows):
        asked.append(rows.tolist())
        return y[rows]

    after = select_rounds(pool, "margin", [4, 4, 4], oracle, seed=0, fits=fits)
    assert [len(a) for a in after] == [4, 8, 12] and len(set(after[-1].tolist())) == 12
    assert asked[0] == s.pick_probcover(pool.embedding, np.zeros(60, bool), 4, 0, 4)[0].tolist()  # the cold start
    rows = after[1]
    picked, why = STRATEGIES["margin"](Round(pool, rows, y[rows], 4, 0, fits))
    assert picked.tolist() == asked[2] and all(w.startswith("margin: ") for w in why)
    # the round's model is the one the margins came from (memoised, not trained again)
    proba = fits.model("student", rows, y[rows]).predict_proba(pool.student)
    assert picked.tolist() == s.pick_margin(proba, np.isin(np.arange(60), rows), 4, pool.overlaps)[0].tolist()


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory) -> str:
    from model_datasets import build_dataset

    return f"{build_dataset(tmp_path_factory.mktemp('sel'), sessions_per_class=3, seconds=20.0, unlabelled_per_class=1)}@1.0.0"


def unlabelled_windows(target: str) -> set[tuple[str, int]]:
    from saeda_collect.dataset import open_version

    table = open_version(target).window_table(include_unlabelled=True)
    table = table[(table.split == "train") & ~table.labelled]
    return set(zip(table.session_id, table.window.astype(int), strict=True))


@pytest.mark.slow
def test_select_for_budget_names_k_unlabelled_windows_with_why(tiny_dataset):
    from saeda_model.selection import select_for_budget

    picks = select_for_budget(tiny_dataset, 5, run=None, seed=0)
    assert len(picks) == 5 and all(set(p) == {"session_id", "window", "why"} for p in picks)
    chosen = {(p["session_id"], p["window"]) for p in picks}
    assert len(chosen) == 5 and chosen <= unlabelled_windows(tiny_dataset)
    # the README's claim: ProbCover (the strategy the benchmark kept) on the lidar embedding
    assert all(isinstance(p["window"], int) and p["why"].startswith("probcover: covers ") and "\n" not in p["why"] for p in picks)
    assert select_for_budget(tiny_dataset, 5, run=None, seed=0) == picks  # seeded


@pytest.mark.slow
def test_select_for_budget_refuses_a_bad_budget_target_or_run_in_one_line(tiny_dataset, tmp_path):
    from saeda_model.selection import select_for_budget

    n = len(unlabelled_windows(tiny_dataset))
    cases = [
        (dict(target=tiny_dataset, budget=0), "--budget 0: ask for at least 1"),
        (dict(target=tiny_dataset, budget=n + 1), f"--budget {n + 1}: .* has {n} train-split windows without a label"),
        (dict(target=str(tmp_path / "nowhere"), budget=1), "nowhere"),
        (dict(target=tiny_dataset, budget=1, run=str(tmp_path)), "not a run folder"),
    ]
    for kwargs, message in cases:
        with pytest.raises(SaedaError, match=message) as err:
            select_for_budget(**{"run": None} | kwargs)
        assert "\n" not in str(err.value)
