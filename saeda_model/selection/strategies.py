"""Active selection strategies as functions over arrays: numpy in, candidate rows out.

Every function picks `k` rows among those not yet labelled (`labelled`: a bool mask over
the pool) and returns them best first, each with its score:

- `pick_random`: uniform, blind to classes (an annotator cannot pick by a class not known yet).
- `pick_margin`: the smallest gap between a model's two most probable classes
  (uncertainty sampling; Scheffer et al. 2001).
- `pick_disagreement`: the largest KL(teacher || student) between a rich-sensor teacher's
  and a poor-sensor student's class probabilities on the same moments (the rig's pairs).
- `pick_typiclust`, `pick_probcover`: cold start on an embedding, no model needed
  (Hacohen et al. 2022; Yehuda et al. 2022), through scikit-activeml's implementations.

Windows of one session overlap in time and look alike, so the score-ranked strategies
skip a window overlapping one already picked (`Overlaps`): eight near-copies of one
uncertain moment teach less than eight moments.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

Picks = tuple[np.ndarray, np.ndarray]  # (rows best first, their scores)
EMBEDDING_DIMS = 16  # PCA components of the cold-start embedding (docs/decisions.md, D-15)
TYPICALITY_NEIGHBOURS = 20  # TypiClust's k for typicality, the paper's choice
# ProbCover holds every pairwise distance: 4000 windows (5.6 h of 5 s windows at a 3 s
# stride) are 128 MB of them; a larger pool is covered through a seeded sample of it.
MAX_COVER_POOL = 4000


@dataclass(frozen=True, eq=False)
class Overlaps:
    """Which windows share frames: same session and starts closer than a window's length."""

    sessions: np.ndarray  # (N,) session code per window
    starts_s: np.ndarray  # (N,) window start, seconds from its session's start
    length_s: float

    def of(self, row: int) -> np.ndarray:
        """Bool mask of the windows overlapping window `row` (itself included)."""
        return (self.sessions == self.sessions[row]) & (np.abs(self.starts_s - self.starts_s[row]) < self.length_s)


def unlabelled_rows(labelled: np.ndarray, k: int) -> np.ndarray:
    rows = np.flatnonzero(~labelled)
    if not 1 <= k <= len(rows):
        raise ValueError(f"k={k}: pick between 1 and the {len(rows)} windows not labelled yet")
    return rows


def pick_random(labelled: np.ndarray, k: int, rng: np.random.Generator) -> Picks:
    rows = rng.choice(unlabelled_rows(labelled, k), size=k, replace=False)
    return rows, np.zeros(k)


def top_scoring(scores: np.ndarray, labelled: np.ndarray, k: int, overlaps: Overlaps | None = None) -> Picks:
    """The k highest-scoring unlabelled rows, skipping rows overlapping one picked, as long
    as enough remain (then overlapping ones fill the rest); ties go to the lower row."""
    rows = unlabelled_rows(labelled, k)
    order = rows[np.argsort(-scores[rows], kind="stable")]
    picked: list[int] = []
    blocked = np.zeros(len(scores), bool)
    for row in order:
        if len(picked) == k:
            break
        if not blocked[row]:
            picked.append(int(row))
            if overlaps is not None:
                blocked |= overlaps.of(row)
    picked += [int(r) for r in order if r not in picked][: k - len(picked)]
    return np.asarray(picked), scores[picked]


def margins(proba: np.ndarray) -> np.ndarray:
    """Most probable minus second most probable class, per row (1 with a single class)."""
    if proba.shape[1] < 2:
        return np.ones(len(proba))
    top = np.sort(proba, axis=1)
    return top[:, -1] - top[:, -2]


def pick_margin(proba: np.ndarray, labelled: np.ndarray, k: int, overlaps: Overlaps | None = None) -> Picks:
    """Rows of the smallest margins; the score returned is the margin."""
    rows, neg = top_scoring(-margins(proba), labelled, k, overlaps)
    return rows, -neg


def disagreements(teacher: np.ndarray, student: np.ndarray) -> np.ndarray:
    """KL(teacher || student) per row, in nats: where the student misses what the teacher sees."""
    p, q = np.clip(teacher, 1e-9, 1.0), np.clip(student, 1e-9, 1.0)
    return np.sum(p * (np.log(p) - np.log(q)), axis=1)


def pick_disagreement(teacher: np.ndarray, student: np.ndarray, labelled: np.ndarray, k: int, overlaps: Overlaps | None = None) -> Picks:
    """Rows where teacher and student (class probabilities, same columns) differ most."""
    if teacher.shape != student.shape:
        raise ValueError(f"teacher probabilities {teacher.shape} and student's {student.shape}: same rows, same classes")
    return top_scoring(disagreements(teacher, student), labelled, k, overlaps)


def embedding(images: np.ndarray, dims: int = EMBEDDING_DIMS) -> np.ndarray:
    """(N, dims) unit vectors: PCA of the standardised flattened images. ProbCover's radii
    are meant for unit-norm features (unnormalised, every pick fell into 3 classes of 8)."""
    from sklearn.decomposition import PCA

    flat = np.asarray(images, dtype=np.float64).reshape(len(images), -1)
    flat = (flat - flat.mean(0)) / (flat.std(0) + 1e-6)
    z = PCA(min(dims, *flat.shape), svd_solver="full").fit_transform(flat)
    return z / np.maximum(np.linalg.norm(z, axis=1, keepdims=True), 1e-12)


def _query(strategy: object, z: np.ndarray, labelled: np.ndarray, k: int) -> Picks:
    """Run a scikit-activeml pool strategy: labelled rows marked 0, the others missing (NaN)."""
    rows = unlabelled_rows(labelled, k)
    y = np.where(labelled, 0.0, np.nan)
    with warnings.catch_warnings():  # a delta or cluster fallback it warns of is the documented behaviour
        warnings.simplefilter("ignore")
        picked, utilities = strategy.query(z, y, candidates=rows, batch_size=k, return_utilities=True)  # type: ignore[attr-defined]
    picked = np.asarray(picked, dtype=int)
    return picked, utilities[np.arange(k), picked]


def pick_typiclust(z: np.ndarray, labelled: np.ndarray, k: int, seed: int) -> Picks:
    """The most typical window of each of the k largest clusters holding no labelled window
    (KMeans into labelled + k clusters); score: typicality (1 / mean distance to 20 neighbours)."""
    from skactiveml.pool import TypiClust

    return _query(TypiClust(random_state=seed, k=min(TYPICALITY_NEIGHBOURS, len(z) - 1)), z, labelled, k)


def pick_probcover(z: np.ndarray, labelled: np.ndarray, k: int, seed: int, n_classes: int) -> Picks:
    """Greedy cover of the embedding by balls of a radius chosen for cluster purity: each
    pick covers the most windows not covered yet; score: how many it covers. Beyond
    `MAX_COVER_POOL` windows, on the labelled ones and a seeded sample of the others."""
    from skactiveml.pool import ProbCover

    unlabelled_rows(labelled, k)
    rows = np.arange(len(z))
    if len(z) > MAX_COVER_POOL:
        others = np.flatnonzero(~labelled)
        keep = np.random.default_rng([seed, 11]).choice(others, size=max(k, MAX_COVER_POOL - int(labelled.sum())), replace=False)
        rows = np.sort(np.concatenate([np.flatnonzero(labelled), keep]))
    picked, scores = _query(ProbCover(n_classes=max(2, n_classes), random_state=seed), z[rows], labelled[rows], k)
    return rows[picked], scores
