"""Selection in rounds: the candidate pool, the models a round trains, and the strategies
that drive them.

A `Pool` holds every candidate window's image from both sensors (row i of `teacher` and of
`student` are the same moment: the rig's pairs). A round asks a strategy for `k` more rows
given the rows labelled so far and their labels; strategies that need a model train it on
those labels with `Fits` (TargetOnly, seeded, memoised, so a benchmark scores the very
model a round asked). With nothing labelled yet, or one class only, the model-driven
strategies fall back to the cold start (`COLD_START`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from saeda_model.selection import strategies as s

COLD_START = "probcover"
# Every chosen label trains: a held-out share of 8-40 labels is 1-6 windows, on which the
# default stopping restored the one-epoch weights of a model that predicts one class
# (measured, docs/decisions.md, D-15); the training loss decides instead.
FIT_SETTINGS: dict[str, Any] = {"val_fraction": 0.0, "max_epochs": 100}


@dataclass(frozen=True, eq=False)  # arrays: identity, not element-wise equality
class Pool:
    """The candidates: (N, C, H, W) images of the rich sensor (teacher) and of the poor one
    (student, the robot's), the same moments row by row."""

    teacher: np.ndarray
    student: np.ndarray
    overlaps: s.Overlaps
    n_classes: int
    names: tuple[str, str] = ("lidar", "radar")  # the sensors, for the `why` lines

    def __post_init__(self) -> None:
        if len(self.teacher) != len(self.student) or len(self.teacher) != len(self.overlaps.sessions):
            raise ValueError(
                f"pool of {len(self.teacher)} teacher, {len(self.student)} student windows and {len(self.overlaps.sessions)} window records: one of each per window"
            )

    def __len__(self) -> int:
        return len(self.teacher)

    @cached_property
    def embedding(self) -> np.ndarray:
        """The cold start's embedding of the teacher's images, computed once."""
        return s.embedding(self.teacher)


@dataclass
class Fits:
    """TargetOnly models trained on the labels so far, one per sensor and labelled set,
    memoised; `proba` gives their class probabilities on the whole pool."""

    pool: Pool
    seed: int = 0
    settings: dict[str, Any] = field(default_factory=lambda: dict(FIT_SETTINGS))  # TargetOnly's
    models: dict[tuple[str, tuple[int, ...]], Any] = field(default_factory=dict)

    def model(self, sensor: str, rows: np.ndarray, labels: np.ndarray) -> Any:
        """The fitted model of `sensor` ("teacher" or "student") on `rows` labelled `labels`."""
        from saeda_model.methods.target_only import TargetOnly

        key = (sensor, tuple(int(r) for r in rows))
        if key not in self.models:
            images = getattr(self.pool, sensor)
            x = images[np.asarray(rows, dtype=int)]
            # Every pool window enters the input scaling, as every unlabelled window does in a run.
            self.models[key] = TargetOnly(seed=self.seed, **self.settings).fit(x, labels, x, labels, images)
        return self.models[key]

    def proba(self, sensor: str, rows: np.ndarray, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(probabilities (N, classes seen), the classes in column order) on the whole pool."""
        model = self.model(sensor, rows, labels)
        return model.predict_proba(getattr(self.pool, sensor)), model.classes_


@dataclass(frozen=True)
class Round:
    """What a strategy gets: the pool, what is labelled so far, and how many to add."""

    pool: Pool
    rows: np.ndarray  # labelled rows so far
    labels: np.ndarray  # their labels
    k: int
    seed: int
    fits: Fits

    @property
    def labelled(self) -> np.ndarray:
        mask = np.zeros(len(self.pool), bool)
        mask[self.rows] = True
        return mask

    @property
    def needs_cold_start(self) -> bool:
        return len(set(self.labels.tolist())) < 2


Picked = tuple[np.ndarray, list[str]]  # rows best first, one `why` line each
Strategy = Callable[[Round], Picked]


def random_round(r: Round) -> Picked:
    rows, _ = s.pick_random(r.labelled, r.k, np.random.default_rng([r.seed, len(r.rows)]))
    return rows, [f"random: drawn uniformly among the unlabelled windows (seed {r.seed})"] * len(rows)


def typiclust_round(r: Round) -> Picked:
    rows, scores = s.pick_typiclust(r.pool.embedding, r.labelled, r.k, r.seed)
    return rows, [
        f"typiclust: most typical window of a cluster without labels in the {r.pool.names[0]} embedding (typicality {v:.2f})"
        for v in scores
    ]


def probcover_round(r: Round) -> Picked:
    rows, scores = s.pick_probcover(r.pool.embedding, r.labelled, r.k, r.seed, r.pool.n_classes)
    return rows, [f"probcover: covers {v:.0f} windows of the {r.pool.names[0]} embedding not covered yet" for v in scores]


def margin_round(r: Round) -> Picked:
    if r.needs_cold_start:
        return STRATEGIES[COLD_START](r)
    proba, classes = r.fits.proba("student", r.rows, r.labels)
    rows, scores = s.pick_margin(proba, r.labelled, r.k, r.pool.overlaps)
    model = f"the {r.pool.names[1]} model on {len(r.rows)} labels"
    return rows, [f"margin: {_top(proba[i], classes)} by {v:.2f} for {model}" for i, v in zip(rows, scores, strict=True)]


def disagreement_round(r: Round) -> Picked:
    if r.needs_cold_start:
        return STRATEGIES[COLD_START](r)
    teacher, classes = r.fits.proba("teacher", r.rows, r.labels)
    student, _ = r.fits.proba("student", r.rows, r.labels)
    rows, scores = s.pick_disagreement(teacher, student, r.labelled, r.k, r.pool.overlaps)
    t, u = r.pool.names
    return rows, [
        f"disagreement: {t} teacher {classes[teacher[i].argmax()]}, {u} student {classes[student[i].argmax()]} (KL {v:.2f})"
        for i, v in zip(rows, scores, strict=True)
    ]


def _top(p: np.ndarray, classes: np.ndarray) -> str:
    first, second = np.argsort(-p)[:2]
    return f"{classes[first]} over {classes[second]}"


STRATEGIES: dict[str, Strategy] = {
    "random": random_round,
    "typiclust": typiclust_round,
    "probcover": probcover_round,
    "margin": margin_round,
    "disagreement": disagreement_round,
}


def select_rounds(
    pool: Pool,
    strategy: str,
    sizes: Sequence[int],
    oracle: Callable[[np.ndarray], np.ndarray],
    *,
    seed: int = 0,
    fits: Fits | None = None,
    rows: np.ndarray | None = None,
    labels: np.ndarray | None = None,
) -> list[np.ndarray]:
    """Run `strategy` for len(sizes) rounds of sizes[i] picks each, asking `oracle(rows)` for
    the labels of each round's picks (an annotator; a benchmark's hidden truth). Starts
    from `rows` labelled `labels` (default none). Returns the labelled rows after each round."""
    if strategy not in STRATEGIES:
        raise ValueError(f"strategy {strategy!r}: use one of {', '.join(STRATEGIES)}")
    fits = fits or Fits(pool, seed)
    rows = np.zeros(0, int) if rows is None else np.asarray(rows, dtype=int)
    labels = np.zeros(0, object) if labels is None else np.asarray(labels, dtype=object)
    after: list[np.ndarray] = []
    for k in sizes:
        picked, _ = STRATEGIES[strategy](Round(pool, rows, labels, k, seed, fits))
        rows, labels = np.concatenate([rows, picked]), np.concatenate([labels, oracle(picked)])
        after.append(rows.copy())
    return after
