"""How separable the simulated classes are: window features and session-split scores.

Used by tools/calibrate_simulator.py (to tune surfaces.py) and by the tests (a fast
check that lidar wins on floor types and radar on sandpaper). Features per 5 s
window: per-pixel temporal mean and std, block-downsampled; lidar invalid codes
are masked and their per-pixel fraction is a feature of its own. Scores always
split by session (train on some sessions, test on others) so a model has to
generalise across sessions instead of memorising one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from saeda_collect.config import arena_shape
from saeda_collect.devices.hps3d import protocol as hps3d
from saeda_collect.devices.walabot import facts as walabot
from saeda_collect.meanstd import meanstd
from saeda_collect.simulation.render import make_renderer
from saeda_collect.simulation.scene import stable_hash
from saeda_collect.tasks import get_task

# The simulated rig's sensors: the drivers' nominal rates and default frames.
FPS = {"lidar": hps3d.NOMINAL_FPS, "radar": walabot.NOMINAL_FPS}
SHAPE = {"lidar": hps3d.DEPTH_SHAPE, "radar": arena_shape(walabot.DEFAULT_ARENA, "sensor", "slice")}
BLOCK = {"lidar": (4, 8), "radar": (3, 4)}


def block_mean(image: np.ndarray, block: tuple[int, int]) -> np.ndarray:
    """Mean over (block) tiles of the last two axes, cropping the remainder."""
    h, w = image.shape[-2] // block[0], image.shape[-1] // block[1]
    crop = image[..., : h * block[0], : w * block[1]]
    return crop.reshape(*image.shape[:-2], h, block[0], w, block[1]).mean(axis=(-3, -1))


def window_features(modality: str, frames: np.ndarray) -> np.ndarray:
    """One window (N, H, W) of raw frames -> a flat feature vector."""
    if modality == "lidar":
        valid = frames < hps3d.INVALID_MIN
        # Deviations from a per-window reference keep float32 sums exact enough (and fast).
        ref = np.float32(np.median(frames[0][valid[0]])) if valid[0].any() else np.float32(0)
        mean, std, valid_fraction = meanstd(frames.astype(np.float32) - ref, valid)
        seen = valid_fraction > 0
        fill = np.where(seen, mean + ref, (mean[seen].mean() + ref) if seen.any() else 0.0)  # a pixel never seen: the others' mean
        parts = [fill, std, 100.0 * valid_fraction]  # mm, mm, % valid
    else:
        mean, std, _ = meanstd(frames.astype(np.float32), np.ones(frames.shape, bool))
        parts = [mean, std]
    return np.concatenate([block_mean(p, BLOCK[modality]).ravel() for p in parts])


@dataclass(frozen=True)
class SessionPlan:
    sessions_per_class: int = 6
    duration_s: float = 60.0
    length_s: float = 5.0
    stride_s: float = 3.0
    seed: int = 0


def session_features(modality: str, task: str, label: str, session: int, plan: SessionPlan) -> np.ndarray:
    """Feature matrix (windows, features) of one simulated session."""
    # One rig (fixed device seed) records every session; each session is its own scene.
    scene_seed = stable_hash("calibration", plan.seed, task, label, session) % 2**31
    renderer = make_renderer(modality, label, task, SHAPE[modality], plan.seed, scene_seed=scene_seed)
    fps = FPS[modality]
    frames = np.stack([renderer.frame(k / fps) for k in range(int(plan.duration_s * fps))])
    per_window, step = int(plan.length_s * fps), plan.stride_s * fps
    starts = np.arange(0, len(frames) - per_window + 1e-9, step).astype(int)
    return np.stack([window_features(modality, frames[s : s + per_window]) for s in starts])


def dataset(modality: str, task: str, plan: SessionPlan, progress=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(X, y, groups): windows of every session of every label; y is the label or its target."""
    spec = get_task(task)
    xs, ys, groups = [], [], []
    for label in spec.labels:
        for s in range(plan.sessions_per_class):
            x = session_features(modality, task, label, s, plan)
            xs.append(x)
            ys += [spec.targets.get(label, label)] * len(x)
            groups += [s] * len(x)
            if progress is not None:
                progress()
    return np.concatenate(xs), np.array(ys), np.array(groups)


def session_split_score(task: str, x: np.ndarray, y: np.ndarray, groups: np.ndarray, folds: int = 3, components: int = 20) -> float:
    """Accuracy (classification) or R^2 (regression) over folds that hold out whole sessions."""
    from sklearn.decomposition import PCA
    from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
    from sklearn.linear_model import Ridge
    from sklearn.metrics import accuracy_score, r2_score
    from sklearn.model_selection import GroupKFold
    from sklearn.pipeline import make_pipeline

    regression = get_task(task).kind == "regression"
    predictions = np.empty(len(y), dtype=y.dtype)
    for train, test in GroupKFold(n_splits=folds).split(x, y, groups):
        # PCA first: a few sessions per class cannot fit a linear model on ~1000 raw pixels.
        # No per-feature standardising: it would blow pure-noise pixels up to the signal's size.
        head = Ridge(alpha=1.0) if regression else LinearDiscriminantAnalysis()
        model = make_pipeline(PCA(min(components, len(train) - 1)), head).fit(x[train], y[train])
        predictions[test] = model.predict(x[test])
    return float(r2_score(y, predictions) if regression else accuracy_score(y, predictions))
