"""Windows of a dataset version as fixed-size float32 tensors, for the trainers.

One window of one sensor becomes a (C, H, W) image:

1. its frames are resampled on a uniform grid at the sensor's nominal rate (the
   nearest frame by host stamp), so every window has the same number of frames
   whatever the drops;
2. invalid lidar pixels (codes >= 65300: no return, saturation) are masked;
3. values are normalised with the version's stored statistics of that modality
   (z = (x - mean) / std; a masked pixel becomes 0, the modality's mean);
4. the view: "meanstd" (default) gives the temporal mean and std image (masked
   frames left out of both) and, for a sensor with invalid codes (the lidar), a
   third channel: the fraction of frames with a valid return per pixel. Lost
   returns are what water and specular surfaces do to a lidar; without this channel
   masking erases that cue (lidar-only accuracy on the simulated floor data: 0.78
   with 2 channels, 0.96 with 3). "stack" gives the frames as channels;
5. an optional bilinear resize to (H, W).

`WindowDataset` is a torch Dataset over a split of a version; every item holds the
SAME window of every requested sensor (the paired loader). Decoded windows are
kept in memory after their first read (the datasets are small).
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any, Protocol

import numpy as np
import torch
import torch.nn.functional as F
from torch.utils.data import DataLoader, Dataset

from saeda_collect.dataset.layout import LIDAR_INVALID_MIN
from saeda_collect.dataset.reader import DatasetVersion, open_version
from saeda_collect.dataset.stats import modality
from saeda_collect.errors import DatasetError

VIEWS = ("meanstd", "stack")


class SessionLike(Protocol):
    """What decoding needs of a session: a session folder or a session in a dataset."""

    attrs: dict[str, Any]

    def frames(self, sensor: str) -> Any: ...
    def seconds(self, sensor: str) -> np.ndarray: ...
    def fps(self, sensor: str) -> float: ...


@dataclass(frozen=True)
class ViewSpec:
    """How a window becomes an image: view, output size, window length (s)."""

    view: str = "meanstd"
    size: tuple[int, int] | None = None
    length_s: float = 5.0

    def __post_init__(self) -> None:
        if self.view not in VIEWS:
            raise DatasetError(f"--view {self.view!r}: use one of {', '.join(VIEWS)}")
        if self.size is not None and min(self.size) < 4:
            raise DatasetError(f"--size {self.size[0]}x{self.size[1]}: both sides must be >= 4")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self) | {"size": list(self.size) if self.size else None}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ViewSpec:
        return cls(d["view"], tuple(d["size"]) if d.get("size") else None, float(d["length_s"]))


def parse_size(text: str | None) -> tuple[int, int] | None:
    """'32x32' -> (32, 32); None or '' -> None (keep the sensor's size)."""
    if not text:
        return None
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not m:
        raise DatasetError(f"--size {text!r}: write HxW, e.g. 32x32")
    return int(m.group(1)), int(m.group(2))


@dataclass(frozen=True)
class Norm:
    """Normalisation of one modality: z = (x - mean) / std, and its invalid codes."""

    mean: float
    std: float
    invalid_min: int | None = None

    @classmethod
    def from_stats(cls, kind: str, stats: Mapping[str, Any], source: str = "dataset") -> Norm:
        s = stats.get(kind)
        if not s or "mean" not in s:
            raise DatasetError(f"{source}: no statistics for modality {kind!r} (train split empty?); add train sessions and tag a new version")
        return cls(float(s["mean"]), float(s["std"]) or 1.0, LIDAR_INVALID_MIN if kind == "lidar" else None)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def grid_indices(seconds: np.ndarray, start_s: float, fps: float, length_s: float) -> np.ndarray:
    """Index of the frame nearest (by stamp) to each point of the uniform grid
    start_s + k / fps, k = 0 .. round(length_s * fps) - 1; `seconds` sorted, non-empty.
    A dropped frame is filled by its nearest neighbour."""
    n = max(1, int(round(length_s * fps)))
    grid = start_s + np.arange(n) / fps
    right = np.clip(np.searchsorted(seconds, grid), 1, len(seconds) - 1) if len(seconds) > 1 else np.zeros(n, int)
    if len(seconds) == 1:
        return right
    left = right - 1
    return np.where(np.abs(seconds[left] - grid) <= np.abs(seconds[right] - grid), left, right)


def frames_to_image(frames: np.ndarray, norm: Norm, spec: ViewSpec) -> np.ndarray:
    """(T, H, W) raw frames on the grid -> (C, H', W') float32, normalised, masked, resized."""
    x = frames.astype(np.float32)
    valid = frames < norm.invalid_min if norm.invalid_min is not None else np.ones(frames.shape, bool)
    z = np.where(valid, (x - norm.mean) / norm.std, np.nan).astype(np.float32)
    if spec.view == "stack":
        image = np.nan_to_num(z, nan=0.0)
    else:
        count = valid.sum(axis=0)
        mean = np.where(count > 0, np.nansum(z, axis=0) / np.maximum(count, 1), 0.0)
        var = np.where(count > 0, np.nansum((z - mean) ** 2, axis=0) / np.maximum(count, 1), 0.0)
        channels = [mean, np.sqrt(var)] + ([count / len(frames)] if norm.invalid_min is not None else [])
        image = np.stack(channels).astype(np.float32)
    if spec.size is not None and tuple(image.shape[1:]) != tuple(spec.size):
        t = F.interpolate(torch.from_numpy(image)[None], size=spec.size, mode="bilinear", antialias=True, align_corners=False)
        image = t[0].numpy()
    return np.ascontiguousarray(image, dtype=np.float32)


def decode_window(session: SessionLike, sensor: str, start: int, stop: int, start_s: float, norm: Norm, spec: ViewSpec) -> np.ndarray:
    """One window of one sensor of a session as a (C, H, W) float32 image."""
    if stop <= start:
        raise DatasetError(f"session {getattr(session, 'path', '?')}: sensor {sensor!r} has no frames in the window at {start_s:.1f} s")
    seconds = session.seconds(sensor)[start:stop]
    frames = np.asarray(session.frames(sensor)[start:stop])
    idx = grid_indices(seconds, start_s, session.fps(sensor), spec.length_s)
    return frames_to_image(frames[idx], norm, spec)


def sensor_norms(version: DatasetVersion, sensors: Sequence[str]) -> dict[str, Norm]:
    """The normalisation of each sensor, from the version's statistics of its modality."""
    attrs = version.session_doc(version.sessions()[0])["session"] if version.sessions() else {}
    return {s: Norm.from_stats(modality(attrs, s), version.stats, version.source) for s in sensors}


class WindowDataset(Dataset):
    """The windows of one split (or all, split=None) of a version, every sensor paired.

    Item i: ({sensor: (C, H, W) float32 tensor}, label) with the label a class name
    (classification) or the regression target (float).
    """

    def __init__(
        self,
        version: DatasetVersion | str,
        sensors: Sequence[str],
        *,
        split: str | None = "train",
        spec: ViewSpec = ViewSpec(),
        include_low_quality: bool = False,
    ) -> None:
        self.version = open_version(version) if isinstance(version, str) else version
        self.sensors, self.spec = list(sensors), spec
        table = self.version.window_table(include_low_quality=include_low_quality)
        self.table = (table if split is None else table[table["split"] == split]).reset_index(drop=True)
        missing = [s for s in self.sensors if f"{s}_start" not in self.table.columns]
        if missing:
            raise DatasetError(f"{self.version.source}: no sensor {missing[0]!r} in this version (sensors: {self._known()})")
        self.norms = sensor_norms(self.version, self.sensors)
        self.is_regression = self.version.task.kind == "regression"
        self._y = self.labels()
        self._cache: dict[int, dict[str, np.ndarray]] = {}
        self._sessions: dict[str, Any] = {}
        self._stack: dict[str, np.ndarray] | None = None  # every window stacked, built on first batch

    def _known(self) -> str:
        return ", ".join(sorted(c[: -len("_start")] for c in self.table.columns if c.endswith("_start")))

    def __len__(self) -> int:
        return len(self.table)

    def labels(self) -> np.ndarray:
        """Class names (object array) or regression targets (float64), one per window."""
        col = "target" if self.is_regression else "label"
        return self.table[col].to_numpy(dtype=np.float64 if self.is_regression else object)

    def images(self, i: int) -> dict[str, np.ndarray]:
        """The (C, H, W) float32 image of window i for every sensor (cached)."""
        if i not in self._cache:
            row = self.table.iloc[i]
            sid = row["session_id"]
            session = self._sessions.setdefault(sid, self.version.session(sid))
            self._cache[i] = {
                s: decode_window(session, s, int(row[f"{s}_start"]), int(row[f"{s}_stop"]), float(row["start_s"]), self.norms[s], self.spec)
                for s in self.sensors
            }  # fmt: skip
        return self._cache[i]

    def __getitem__(self, i: int) -> tuple[dict[str, torch.Tensor], Any]:
        return {s: torch.from_numpy(a) for s, a in self.images(i).items()}, self._y[i]

    def __getitems__(self, rows: list[int]) -> tuple[dict[str, torch.Tensor], list[Any]]:
        """A whole minibatch at once (torch's DataLoader calls this): one fancy-index
        per sensor into the stacked cache instead of a tensor per window."""
        stacked = self._stacked()
        return {s: torch.from_numpy(a[rows]) for s, a in stacked.items()}, self._y[rows].tolist()

    def _stacked(self) -> dict[str, np.ndarray]:
        if self._stack is None:
            self._stack = {s: self.arrays(s) for s in self.sensors}
        return self._stack

    def arrays(self, sensor: str, rows: Sequence[int] | np.ndarray | None = None) -> np.ndarray:
        """(N, C, H, W) float32 of `sensor` over `rows` (default: every window) for numpy APIs."""
        rows = range(len(self)) if rows is None else rows
        images = [self.images(int(i))[sensor] for i in rows]
        if not images:
            raise DatasetError(f"{self.version.source}: no windows to stack for sensor {sensor!r}")
        return np.stack(images)

    def preload(self, on_window: Any = None) -> None:
        """Decode every window now (e.g. under a progress bar)."""
        for i in range(len(self)):
            self.images(i)
            if on_window is not None:
                on_window(i)


def _collate(batch: Any) -> tuple[dict[str, torch.Tensor], list[Any]]:
    if isinstance(batch, tuple):  # already a batch, from WindowDataset.__getitems__
        return batch
    sensors = batch[0][0].keys()
    return {s: torch.stack([item[0][s] for item in batch]) for s in sensors}, [item[1] for item in batch]


def paired_loader(dataset: WindowDataset, *, batch_size: int = 32, shuffle: bool = True, seed: int = 0) -> DataLoader:
    """Minibatches ({sensor: (B, C, H, W)}, [labels]) holding the same windows in every sensor."""
    generator = torch.Generator().manual_seed(seed)
    return DataLoader(dataset, batch_size=batch_size, shuffle=shuffle, generator=generator, collate_fn=_collate)
