"""The latent scene both simulated sensors of a session observe.

A scene is drawn once from (surface, scene_seed): the session's own variation of
the surface (mounting height, speed, texture amplitude, radar gain, wet
coverage, sheet angle), the floor under the robot as maps on a grid of lidar
pixels (relief in mm, water in 0..1, lidar loss probability), per-position
summaries the radar sees (local wetness, local roughness, multipath fading),
and the robot's trajectory as smooth functions of the session time t (s).
Radar and lidar read the same maps at the same t, so paired windows co-vary.
"""

from __future__ import annotations

import functools
import math
import zlib

import numpy as np

from saeda_collect.simulation.surfaces import (
    FLOOR_LENGTH_PX,
    FLOOR_ROWS,
    LIDAR_FOV_DEG,
    RADAR_FADING_SD,
    VIEW_COLS,
    LidarLook,
    Surface,
)

SUPERSAMPLE = 4  # sub-samples per pixel when drawing joints narrower than a pixel


def stable_hash(*parts: object) -> int:
    """A 32-bit hash of the parts that is the same in every process (unlike hash())."""
    return zlib.crc32("/".join(str(p) for p in parts).encode())


@functools.lru_cache(maxsize=4)  # ~3 MB per scene
def shared_scene(surface: Surface, scene_seed: int) -> Scene:
    """The scene of (surface, scene_seed), built once for both sensors of a session."""
    return Scene(surface, scene_seed)


def default_scene_seed(task: str, label: str, seed: int) -> int:
    """Scene seed used when none is given: derived from the surface and the seed."""
    return stable_hash("scene", task, label, seed)


def gaussian_field(rng: np.random.Generator, shape: tuple[int, ...], corr_px: tuple[float, ...]) -> np.ndarray:
    """Periodic Gaussian random field, unit variance, Gaussian correlation per axis (px)."""
    white = rng.standard_normal(shape, dtype=np.float32)  # single precision: half the FFT work
    spectrum = np.fft.rfftn(white)  # real input: half the work of a complex FFT
    last = len(shape) - 1
    for axis, (n, corr) in enumerate(zip(shape, corr_px, strict=True)):
        freq = np.fft.rfftfreq(n) if axis == last else np.fft.fftfreq(n)
        kernel = np.exp(-2.0 * (math.pi * freq * max(corr, 1e-3)) ** 2)
        spectrum *= kernel.reshape([-1 if a == axis else 1 for a in range(len(shape))])
    field = np.fft.irfftn(spectrum, s=shape, axes=tuple(range(len(shape))))
    return (field - field.mean()) / (field.std() + 1e-12)


def joint_cover(coord_mm: np.ndarray, period_mm: float, width_mm: float, pitch_mm: float) -> np.ndarray:
    """Fraction of each pixel (centred at coord_mm) covered by joints of a periodic pattern."""
    offsets = (np.arange(SUPERSAMPLE) + 0.5) / SUPERSAMPLE - 0.5
    sub = coord_mm[..., None] + offsets * pitch_mm
    return (np.mod(sub, period_mm) < width_mm).mean(axis=-1)


class Scene:
    """One session's latent world. Arrays are float32 on the (FLOOR_ROWS, FLOOR_LENGTH_PX) grid."""

    def __init__(self, surface: Surface, scene_seed: int) -> None:
        self.surface = surface
        rng = np.random.default_rng([scene_seed, stable_hash(surface.task, surface.label)])
        spread = surface.spread
        self.height_mm = surface.distance_mm + rng.normal(0.0, spread.height_sd_mm)
        self.angle_deg = rng.uniform(-spread.angle_deg, spread.angle_deg)
        self.texture_gain = math.exp(rng.normal(0.0, spread.texture_sd))
        self.radar_gain = math.exp(rng.normal(0.0, spread.radar_gain_sd))
        self.roughness_gain = math.exp(rng.normal(0.0, spread.roughness_sd))
        self.speed_mm_s = rng.uniform(*spread.speed_mm_s)
        self.albedo_gain = math.exp(rng.normal(0.0, spread.albedo_sd))
        half_fov = math.radians(LIDAR_FOV_DEG[1] / 2)
        self.pitch_mm = surface.distance_mm * 2 * math.tan(half_fov) / VIEW_COLS
        self.x0_mm = rng.uniform(0, FLOOR_LENGTH_PX * self.pitch_mm)
        self._phases = rng.uniform(0, 2 * math.pi, 4)
        self.session_key = int(rng.integers(2**31))
        self._build_maps(rng)

    # --- floor maps ------------------------------------------------------------------
    def _build_maps(self, rng: np.random.Generator) -> None:
        shape = (FLOOR_ROWS, FLOOR_LENGTH_PX)
        relief = self.texture_gain * relief_map(self.surface.lidar, shape, self.pitch_mm, rng)
        wet = self._water_map(rng, shape)
        look, water = self.surface.lidar, self.surface.wet
        loss = np.full(shape, look.dropout * self.albedo_gain)
        if water is not None:
            relief = relief * (1.0 - water.smoothing * wet) + water.film_mm * wet
            loss = loss + water.loss * wet
        self.relief = relief.astype(np.float32)
        self.wet = wet.astype(np.float32)
        self.loss = np.clip(loss, 0.0, 1.0).astype(np.float32)
        self.wet_col = view_mean(self.wet)
        rms = np.sqrt(view_mean(self.relief**2) - view_mean(self.relief) ** 2 + 1e-6)
        self.rough_col = np.clip(rms / rms.mean(), 0.5, 2.0).astype(np.float32)
        corr = 200.0 / self.pitch_mm  # multipath fades over ~20 cm of travel
        fading = gaussian_field(rng, (FLOOR_LENGTH_PX,), (corr,))
        fading_sd = 0.0 if self.surface.static else RADAR_FADING_SD  # multipath fades as the robot moves
        self.fading = np.exp(fading_sd * fading).astype(np.float32)

    def _water_map(self, rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
        water = self.surface.wet
        if water is None:
            return np.zeros(shape)
        corr = water.patch_mm / self.pitch_mm
        field = gaussian_field(rng, shape, (corr, corr))
        coverage = float(np.clip(water.coverage + rng.normal(0, self.surface.spread.coverage_sd), 0.1, 0.9))
        threshold = np.quantile(field, 1.0 - coverage)
        puddles = 1.0 / (1.0 + np.exp(-(field - threshold) * 4.0))  # soft puddle edges
        return water.damp + (1.0 - water.damp) * puddles

    # --- trajectory ------------------------------------------------------------------
    def col(self, t: float) -> int:
        """First along-track column of the lidar view at time t (wraps around the map)."""
        p = self._phases
        wobble = 0.0 if self.surface.static else 25.0 * math.sin(2 * math.pi * 0.11 * t + p[0])
        x = self.x0_mm + self.speed_mm_s * t + wobble
        return int(x / self.pitch_mm) % FLOOR_LENGTH_PX

    def height(self, t: float) -> float:
        """Sensor height above the reference surface at time t (mm)."""
        p, j = self._phases, self.surface.spread.jitter_mm
        return self.height_mm + j * (0.7 * math.sin(2 * math.pi * 0.7 * t + p[1]) + 0.5 * math.sin(2 * math.pi * 2.3 * t + p[2]))

    def roll(self, t: float) -> float:
        """Roll of the sensors about the travel axis at time t (radians)."""
        tilt = math.radians(self.surface.spread.tilt_deg)
        return tilt * math.sin(2 * math.pi * 0.45 * t + self._phases[3])


def view_mean(grid: np.ndarray) -> np.ndarray:
    """Mean of the grid over the view starting at each column (wrapping), shape (L,)."""
    cols = grid.mean(axis=0)
    padded = np.concatenate([cols, cols[:VIEW_COLS]])
    csum = np.concatenate([[0.0], np.cumsum(padded)])
    return ((csum[VIEW_COLS : VIEW_COLS + len(cols)] - csum[: len(cols)]) / VIEW_COLS).astype(np.float32)


def relief_map(look: LidarLook, shape: tuple[int, int], pitch_mm: float, rng: np.random.Generator) -> np.ndarray:
    """Surface height (mm, towards the sensor) on the floor grid: boards, tiles, grain, pile, wrinkles."""
    rows, cols = shape
    y = (np.arange(rows) - rows / 2) * pitch_mm + rng.uniform(0, 1000)
    x = np.arange(cols) * pitch_mm
    relief = np.full(shape, look.lift_mm)
    if look.plank_mm > 0:
        relief += boards(look, y, x, pitch_mm, rng)
    if look.tile_mm > 0:
        relief += tiles(look, y, x, pitch_mm, rng)
    if look.rough_mm > 0:
        corr = (look.rough_len_mm[0] / pitch_mm, look.rough_len_mm[1] / pitch_mm)
        relief += look.rough_mm * gaussian_field(rng, shape, corr)
    if look.wave_mm > 0:
        corr = look.wave_len_mm / pitch_mm
        relief += look.wave_mm * gaussian_field(rng, shape, (corr, corr))
    return relief


def boards(look: LidarLook, y: np.ndarray, x: np.ndarray, pitch_mm: float, rng: np.random.Generator) -> np.ndarray:
    """Boards along the travel axis: per-board height steps, side gaps and staggered end joints."""
    board = np.floor(y / look.plank_mm).astype(int)
    uniq, index = np.unique(board, return_inverse=True)
    steps = rng.normal(0, look.step_mm, len(uniq))[index]
    stagger = rng.uniform(0, look.plank_len_mm, len(uniq))
    side = joint_cover(y, look.plank_mm, look.joint_mm, pitch_mm)[:, None]
    # End joints once per board (a few), not once per row.
    ends = joint_cover(x[None, :] + stagger[:, None], look.plank_len_mm, look.joint_mm, pitch_mm)[index]
    gap = np.maximum(side, ends)
    return steps[:, None] * (1 - gap) - look.joint_depth_mm * gap


def tiles(look: LidarLook, y: np.ndarray, x: np.ndarray, pitch_mm: float, rng: np.random.Generator) -> np.ndarray:
    """A tile grid: grout lines both ways and per-tile lippage."""
    iy = np.floor(y / look.tile_mm).astype(int)
    ix = np.floor(x / look.tile_mm).astype(int)
    lippage = rng.normal(0, look.step_mm, (iy.max() - iy.min() + 1, ix.max() + 1))
    steps = lippage[iy - iy.min()][:, ix]
    grout = np.maximum(
        joint_cover(y, look.tile_mm, look.joint_mm, pitch_mm)[:, None],
        joint_cover(x, look.tile_mm, look.joint_mm, pitch_mm)[None, :],
    )
    return steps * (1 - grout) - look.joint_depth_mm * grout
