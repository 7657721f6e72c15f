"""The one path from a dataset version's window to a method's input image.

A `WindowTransform` is made from a dataset version and is then the only thing that
turns frames into model inputs, in `train`, `evaluate`, `predict`, `predict --live`
and `sweep`; it is saved inside `model.pt`. One window of one sensor becomes a
(C, H, W) float32 image:

1. its frames are resampled on a uniform grid at the sensor's nominal rate (the
   nearest frame by host stamp) over the version's window length, so every window
   has the same number of frames whatever the drops;
2. invalid pixels (the codes the session recorded for that sensor) are masked;
3. values are normalised with the version's train-split statistics of that
   sensor's modality over every session (z = (x - mean) / std; a masked pixel
   becomes 0, the modality's mean);
4. the view: "meanstd" (default) gives the temporal mean and std image (masked
   frames left out of both) and, for a sensor with invalid codes, a third channel:
   the fraction of frames with a valid return per pixel (lost returns are what water
   and specular surfaces do to a lidar; masking alone would erase that cue);
   "stack" gives the frames as channels;
5. an optional bilinear resize to (H, W).

A method then scales these images with its own training statistics (its `Scaler`,
in the same checkpoint).
"""

from __future__ import annotations

import math
import re
import reprlib
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any, Protocol

import numpy as np
import torch
import torch.nn.functional as F

from saeda_collect.errors import DatasetError
from saeda_collect.meanstd import meanstd
from saeda_collect.records.fields import mapping, number, sides, text
from saeda_collect.windows import WindowParams

VIEWS = ("meanstd", "stack")
TRANSFORM_FORMAT = "saeda-window-transform/1"
# Bounds on a transform read back from a file (model.pt), besides those of its
# WindowParams: a crafted window length made one window image ask for 80 GB.
MAX_WINDOW_FRAMES = 1024  # frames of one sensor in one window, length_s x fps (5 s of lidar: 85)
MAX_IMAGE_SIDE = 1024  # pixels per side of a frame or a resized image
MAX_IMAGE_VALUES = 1 << 22  # C x H x W of one window image (16 MB of float32)


class SessionFrames(Protocol):
    """What decoding needs of a session: a session folder or a session in a dataset."""

    def frames(self, sensor: str) -> Any: ...
    def seconds(self, sensor: str) -> np.ndarray: ...


@dataclass(frozen=True)
class ViewSpec:
    """The trainer's choice of window image: view and output size (None: the sensor's)."""

    view: str = "meanstd"
    size: tuple[int, int] | None = None

    def __post_init__(self) -> None:
        if self.view not in VIEWS:
            raise DatasetError(f"--view {self.view!r}: use one of {', '.join(VIEWS)}")
        if self.size is not None and min(self.size) < 4:
            raise DatasetError(f"--size {self.size[0]}x{self.size[1]}: both sides must be >= 4")

    def to_dict(self) -> dict[str, Any]:
        return {"view": self.view, "size": list(self.size) if self.size else None}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], *, field: str = "view") -> ViewSpec:
        """What `to_dict` wrote; DatasetError names `field`.view or `field`.size of a bad one."""
        d = mapping(d, field, DatasetError)
        if d.get("view") not in VIEWS:
            raise DatasetError(f"{field}.view: {reprlib.repr(d.get('view'))}, expected one of {', '.join(VIEWS)}")
        size = d.get("size")
        return cls(d["view"], None if size is None else sides(size, 2, f"{field}.size", DatasetError, low=4, high=MAX_IMAGE_SIDE))


def parse_size(text: str | None) -> tuple[int, int] | None:
    """'32x32' -> (32, 32); None, '' or 'native' -> None (keep the sensor's size)."""
    if not text or text.strip().lower() == "native":
        return None
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not m:
        raise DatasetError(f"--size {text!r}: write HxW, e.g. 32x32")
    return int(m.group(1)), int(m.group(2))


@dataclass(frozen=True)
class SensorInput:
    """One sensor's frames as the version holds them, and their normalisation."""

    modality: str
    fps: float  # the nominal rate: the grid a window is resampled on
    frame_shape: tuple[int, int]
    dtype: str
    invalid_min: int | None  # values >= this are invalid codes (None: none are)
    mean: float
    std: float

    def to_dict(self) -> dict[str, Any]:
        return asdict(self) | {"frame_shape": list(self.frame_shape)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], *, field: str = "sensor") -> SensorInput:
        """What `to_dict` wrote; DatasetError names the field (`field`.fps, ...) of a bad one."""
        d = mapping(d, field, DatasetError)
        for key in ("modality", "dtype"):
            text(d.get(key), f"{field}.{key}", DatasetError)
        invalid = d.get("invalid_min")
        if invalid is not None:
            invalid = number(invalid, f"{field}.invalid_min", DatasetError, integer=True)
        return cls(
            d["modality"],
            number(d.get("fps"), f"{field}.fps", DatasetError, positive=True),
            sides(d.get("frame_shape"), 2, f"{field}.frame_shape", DatasetError, low=1, high=MAX_IMAGE_SIDE),
            d["dtype"],
            invalid,
            number(d.get("mean"), f"{field}.mean", DatasetError),
            number(d.get("std"), f"{field}.std", DatasetError, positive=True),
        )


def grid_indices(seconds: np.ndarray, start_s: float, fps: float, length_s: float) -> np.ndarray:
    """Index of the frame nearest (by stamp) to each point of the uniform grid
    start_s + k / fps, k = 0 .. round(length_s * fps) - 1; `seconds` sorted, non-empty.
    A dropped frame is filled by its nearest neighbour."""
    n = max(1, int(round(length_s * fps)))
    grid = start_s + np.arange(n) / fps
    if len(seconds) == 1:
        return np.zeros(n, int)
    right = np.clip(np.searchsorted(seconds, grid), 1, len(seconds) - 1)
    left = right - 1
    return np.where(np.abs(seconds[left] - grid) <= np.abs(seconds[right] - grid), left, right)


def frames_to_image(frames: np.ndarray, sensor: SensorInput, view: ViewSpec) -> np.ndarray:
    """(T, H, W) raw frames on the grid -> (C, H', W') float32, normalised, masked, resized."""
    has_codes = sensor.invalid_min is not None
    valid = frames < sensor.invalid_min if has_codes else np.ones(frames.shape, bool)
    z = ((frames.astype(np.float32) - sensor.mean) / sensor.std).astype(np.float32)
    if view.view == "stack":
        image = np.where(valid, z, np.float32(0.0))
    else:
        mean, std, valid_fraction = meanstd(z, valid)
        image = np.stack([mean, std] + ([valid_fraction] if has_codes else [])).astype(np.float32)
    if view.size is not None and tuple(image.shape[1:]) != tuple(view.size):
        t = F.interpolate(torch.from_numpy(image)[None], size=view.size, mode="bilinear", antialias=True, align_corners=False)
        image = t[0].numpy()
    return np.ascontiguousarray(image, dtype=np.float32)


@dataclass(frozen=True)
class WindowTransform:
    """Window parameters, view and per-sensor inputs of one dataset version."""

    window: WindowParams
    view: ViewSpec
    sensors: dict[str, SensorInput]
    origin: str = ""  # the version it was made from, for messages

    @classmethod
    def for_version(cls, version: Any, sensors: Sequence[str], view: ViewSpec = ViewSpec()) -> WindowTransform:
        """The transform of `sensors` in a dataset version: its windowing, every session's
        recorded sensor semantics, and its train-split statistics per modality."""
        window = version.window_params
        return cls(window, view, {s: _sensor_input(version, s) for s in sensors}, str(version.address))

    def image(self, sensor: str, frames: np.ndarray, seconds: np.ndarray, start_s: float) -> np.ndarray:
        """The (C, H, W) image of a window starting at `start_s` from the frames that
        arrived in it (`seconds`: their stamps, sorted)."""
        spec = self.sensors[sensor]
        if len(frames) == 0:
            raise DatasetError(f"sensor {sensor!r} has no frames in the window at {start_s:.1f} s")
        if self.view.size is None and tuple(frames.shape[1:]) != spec.frame_shape:  # a resize makes any frame fit
            raise DatasetError(f"sensor {sensor!r}: frames are {tuple(frames.shape[1:])}, {self.origin} holds {spec.frame_shape}")
        idx = grid_indices(np.asarray(seconds), start_s, spec.fps, self.window.length_s)
        return frames_to_image(np.asarray(frames)[idx], spec, self.view)

    def window_image(self, session: SessionFrames, sensor: str, start: int, stop: int, start_s: float) -> np.ndarray:
        """One window (frames [start, stop) of `sensor`) of a session as an image."""
        if stop <= start:
            raise DatasetError(f"session {getattr(session, 'path', '?')}: sensor {sensor!r} has no frames in the window at {start_s:.1f} s")
        return self.image(sensor, np.asarray(session.frames(sensor)[start:stop]), session.seconds(sensor)[start:stop], start_s)

    def input_shape(self, sensor: str) -> tuple[int, int, int]:
        """(C, H, W) of `sensor`'s images."""
        spec = self.sensors[sensor]
        channels = round(self.window.length_s * spec.fps) if self.view.view == "stack" else 2 + (spec.invalid_min is not None)
        return (max(1, channels), *(self.view.size or spec.frame_shape))

    def check_applies_to(self, other: WindowTransform) -> None:
        """Refuse data windowed or shaped otherwise than this transform's (one line naming both)."""
        mine, theirs = self.window.to_dict(), other.window.to_dict()
        if (mine["length_s"], mine["stride_s"]) != (theirs["length_s"], theirs["stride_s"]):
            raise DatasetError(f"{other.origin} has windows {_windows(theirs)}, the run was trained on {self.origin} with {_windows(mine)}")
        for name, spec in self.sensors.items():
            got = other.sensors.get(name)
            if got is None:
                raise DatasetError(f"{other.origin} has no sensor {name!r}, which the run (trained on {self.origin}) needs")
            # Frames of another shape are refused even where images are resized: another radar
            # arena (or lidar) samples other places, so a pixel would not mean what it meant.
            if (got.dtype, got.invalid_min, got.frame_shape) != (spec.dtype, spec.invalid_min, spec.frame_shape):
                raise DatasetError(
                    f"sensor {name!r}: {other.origin} holds {_frames(got)}, the run was trained on {self.origin} with {_frames(spec)}"
                )

    def restricted(self, sensors: Sequence[str]) -> WindowTransform:
        """The same transform for a subset of its sensors (e.g. the robot's one)."""
        return WindowTransform(self.window, self.view, {s: self.sensors[s] for s in sensors}, self.origin)

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": TRANSFORM_FORMAT,
            "window": self.window.to_dict(),
            "view": self.view.to_dict(),
            "sensors": {s: v.to_dict() for s, v in self.sensors.items()},
            "origin": self.origin,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], *, field: str = "transform") -> WindowTransform:
        """What `to_dict` wrote, type-checked and bounded (it comes from a file: MAX_WINDOW_FRAMES,
        MAX_IMAGE_SIDE, MAX_IMAGE_VALUES and WindowParams' ranges); DatasetError names the
        field (e.g. `field`.sensors.radar.fps)."""
        d = mapping(d, field, DatasetError)
        if d.get("format") != TRANSFORM_FORMAT:
            raise DatasetError(f"{field}.format: {reprlib.repr(d.get('format'))}, expected {TRANSFORM_FORMAT!r}")
        sensors = {
            str(s): SensorInput.from_dict(v, field=f"{field}.sensors.{s}")
            for s, v in mapping(d.get("sensors"), f"{field}.sensors", DatasetError).items()
        }
        transform = cls(
            WindowParams.parse(d.get("window"), f"{field}.window", DatasetError),
            ViewSpec.from_dict(d.get("view"), field=f"{field}.view"),
            sensors,
            str(d.get("origin", "")),
        )
        transform._check_sizes(field)
        return transform

    def _check_sizes(self, field: str) -> None:
        """Bound what one window costs: the frames it reads and the values of its image."""
        for name, spec in self.sensors.items():
            frames = self.window.length_s * spec.fps
            if frames > MAX_WINDOW_FRAMES:
                raise DatasetError(
                    f"{field}.window.length_s: {self.window.length_s:g} s at {spec.fps:g} fps ({field}.sensors.{name}.fps) "
                    f"is {frames:.3g} frames a window, above the limit of {MAX_WINDOW_FRAMES}"
                )
            shape = self.input_shape(name)
            if math.prod(shape) > MAX_IMAGE_VALUES:
                raise DatasetError(
                    f"{field}: {name} window images of {shape} hold {math.prod(shape)} values, above the limit of {MAX_IMAGE_VALUES}"
                )


def _windows(d: Mapping[str, float]) -> str:
    return f"{d['length_s']:g} s long every {d['stride_s']:g} s"


def _frames(s: SensorInput) -> str:
    codes = "no invalid codes" if s.invalid_min is None else f"invalid codes >= {s.invalid_min}"
    return f"{s.dtype} frames of {s.frame_shape[0]}x{s.frame_shape[1]} with {codes}"


def _sensor_input(version: Any, sensor: str) -> SensorInput:
    """One sensor's input spec: every session must record the same frames for it."""
    seen: dict[tuple[Any, ...], list[str]] = {}
    rates = []
    for sid in version.sessions():
        sensors = version.session_group(sid).session.sensors
        if sensor not in sensors:
            raise DatasetError(f"{version.address}: session {sid} has no sensor {sensor!r}")
        info = sensors[sensor]
        seen.setdefault((info.modality, info.shape[-2:], info.dtype, info.invalid_min), []).append(sid)
        rates.append(info.fps)
    if not seen:
        raise DatasetError(f"{version.address}: no sessions; add sessions and tag a version")
    if len(seen) > 1:
        (a, sa), (b, sb) = list(seen.items())[:2]
        raise DatasetError(
            f"{version.address}: sensor {sensor!r} differs between sessions {sa[0]} ({a}) and {sb[0]} ({b}); one version must hold one kind of frames per sensor"
        )
    (modality, shape, dtype, invalid_min), _ = next(iter(seen.items()))
    stats = version.stats.get(modality)
    if stats is None or stats.mean is None or stats.std is None:
        raise DatasetError(
            f"{version.address}: no statistics for modality {modality!r} (train split empty?); add train sessions and tag a new version"
        )
    # Sessions of one sensor may differ slightly in nominal rate (firmware); the median is the grid.
    return SensorInput(modality, float(np.median(rates)), shape, dtype, invalid_min, stats.mean, stats.std or 1.0)
