"""The lidar and radar renderers: a scene at time t -> one raw frame.

Speed is the point of the layout: everything costly (geometry, templates, banks
of noise) is computed once per session in the constructor; a frame only takes
views into those arrays at offsets picked by a cheap hash of t, combines a few
of them and casts. A frame depends only on (surface, seed, scene seed, t), so
the sensor and `render_frames` give identical arrays for the same times.
"""

from __future__ import annotations

import math

import numpy as np

from saeda_collect.devices.walabot.facts import DEFAULT_ARENA
from saeda_collect.errors import ConfigError
from saeda_collect.simulation import surfaces as S
from saeda_collect.simulation.scene import Scene, default_scene_seed, gaussian_field, shared_scene, stable_hash
from saeda_collect.simulation.surfaces import get_surface

BANK_PAD = (64, 1024)  # extra rows/columns of each noise bank: distinct views per frame
_MASK64 = (1 << 64) - 1


def mix(t: float, salt: int) -> int:
    """A cheap 64-bit hash of a time stamp (splitmix64 finaliser): the per-frame 'RNG'."""
    z = (int(round(t * 1e6)) * 0x9E3779B97F4A7C15 + salt) & _MASK64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK64
    return z ^ (z >> 31)


def bank_view(bank: np.ndarray, shape: tuple[int, ...], key: int) -> np.ndarray:
    """A (shape) view of a padded bank at offsets taken from the bits of key (no copy)."""
    r = key % (bank.shape[-2] - shape[-2] + 1)
    c = (key >> 20) % (bank.shape[-1] - shape[-1] + 1)
    return bank[..., r : r + shape[-2], c : c + shape[-1]]


class LidarRenderer:
    """HPS-3D-like depth frames: uint16 mm with the device's invalid codes."""

    def __init__(self, scene: Scene, shape: tuple[int, ...], seed: int) -> None:
        if len(shape) != 2:
            raise ConfigError(f"lidar shape {shape}: expected (rows, columns)")
        self.scene, self.shape = scene, (int(shape[0]), int(shape[1]))
        rows, cols = self.shape
        pick = np.arange(rows) % S.FLOOR_ROWS
        wrap = np.arange(S.FLOOR_LENGTH_PX + cols) % S.FLOOR_LENGTH_PX
        self.relief = np.ascontiguousarray(scene.relief[pick][:, wrap])
        self.loss = np.ascontiguousarray(scene.loss[pick][:, wrap])
        self._geometry()
        rng = np.random.default_rng([seed, stable_hash("lidar-bank")])
        bank = (rows + BANK_PAD[0], cols + BANK_PAD[1])
        self.noise = (rng.standard_normal(bank) * scene.surface.lidar.noise_mm + 0.5).astype(np.float32)
        self.uniform = rng.random(bank, dtype=np.float32)
        self.salt = stable_hash("lidar", seed, scene.session_key)  # sessions of one device differ

    def _geometry(self) -> None:
        """Range factor per pixel for a plane tilted by the scene angle, and the specular spot."""
        rows, cols = self.shape
        fov_r, fov_c = (math.radians(a / 2) for a in S.LIDAR_FOV_DEG)
        tan_r = np.tan(np.linspace(-fov_r, fov_r, rows))[:, None]
        tan_c = np.tan(np.linspace(-fov_c, fov_c, cols))[None, :]
        norm = np.sqrt(1 + tan_r**2 + tan_c**2)
        a = math.radians(self.scene.angle_deg)
        self.range_factor = (norm / (math.cos(a) + math.sin(a) * tan_c)).astype(np.float32)
        self.roll_ramp = (-self.range_factor * tan_r).astype(np.float32)
        # Angle between each ray and the surface normal: gloss saturates near zero.
        cos_normal = (math.cos(a) + math.sin(a) * tan_c) / norm
        spot = np.degrees(np.arccos(np.clip(cos_normal, -1, 1))) < S.LIDAR_SPOT_DEG
        self.spot_loss = (spot * self.scene.surface.lidar.gloss * self.scene.albedo_gain).astype(np.float32)
        self.codes = np.where(spot, S.LIDAR_SATURATED, S.LIDAR_LOW_AMPLITUDE).astype(np.uint16)

    def frame(self, t: float) -> np.ndarray:
        scene, cols = self.scene, self.shape[1]
        c, h = scene.col(t), scene.height(t)
        key = mix(t, self.salt)
        depth = self.range_factor * h
        depth += (h * scene.roll(t)) * self.roll_ramp
        depth -= self.relief[:, c : c + cols]
        depth += bank_view(self.noise, self.shape, key)
        lost = self.loss[:, c : c + cols] + self.spot_loss
        lost = lost > bank_view(self.uniform, self.shape, key >> 40)
        out = depth.astype(np.uint16)
        np.copyto(out, self.codes, where=lost)
        return out


class RadarRenderer:
    """Walabot-like power images: uint8, (phi, R) or (theta, phi, R)."""

    def __init__(self, scene: Scene, shape: tuple[int, ...], seed: int, arena: dict | None = None) -> None:
        if len(shape) not in (2, 3):
            raise ConfigError(f"radar shape {shape}: expected (phi, R) or (theta, phi, R)")
        self.scene, self.shape = scene, tuple(int(s) for s in shape)
        arena = arena or DEFAULT_ARENA
        phi = np.linspace(arena["phi"][0], arena["phi"][1], self.shape[-2])[:, None]
        r_cm = np.linspace(arena["r"][0], arena["r"][1], self.shape[-1])[None, :]
        theta = np.linspace(arena["theta"][0], arena["theta"][1], self.shape[0]) if len(shape) == 3 else np.zeros(1)
        beam = np.exp(-0.5 * (theta / (2 * S.RADAR_BEAM_DEG)) ** 2).reshape(-1, 1, 1)
        spec, diff, sub = self._templates(phi, r_cm)
        gain = S.RADAR_SCALE * scene.radar_gain
        stack = gain * np.stack([spec, diff, sub])[:, None] * beam[None]  # (3, T, P, R)
        self.templates = np.ascontiguousarray(stack.reshape(3, -1), dtype=np.float32)
        self.clutter = (gain * beam * self._clutter(phi, r_cm, seed)).astype(np.float32).reshape(self._out_shape)
        self._banks(seed)
        self.salt = stable_hash("radar", seed, scene.session_key)

    @property
    def _out_shape(self) -> tuple[int, ...]:
        return self.shape if len(self.shape) == 3 else (1, *self.shape)

    def _templates(self, phi: np.ndarray, r_cm: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Specular, diffuse and sub-floor echo images, each for unit power."""
        look, scene = self.scene.surface.radar, self.scene
        d_cm = scene.height_mm / 10.0
        off = np.radians(phi - scene.angle_deg)
        cos_off = np.clip(np.cos(off), 0.2, 1.0)
        antenna = np.cos(np.radians(phi)) ** 2

        def arc(distance_cm: float) -> np.ndarray:
            r_arc = distance_cm / cos_off
            return np.exp(-0.5 * ((r_cm - r_arc) / S.RADAR_RANGE_SIGMA_CM) ** 2) * (distance_cm / r_arc) ** 2

        width = math.hypot(look.spec_width_deg, S.RADAR_BEAM_DEG)
        lobe = np.exp(-0.5 * (np.degrees(off) / width) ** 2)
        spec = antenna * lobe * arc(d_cm)
        diff = antenna * cos_off**look.diffuse_exp * arc(d_cm)
        delay_cm = d_cm + look.layer_mm * math.sqrt(look.layer_eps) / 10.0
        sub = antenna * np.exp(-0.5 * (np.degrees(off) / (1.5 * width)) ** 2) * arc(delay_cm)
        return spec * look.specular, diff * look.diffuse, sub * look.subsurface

    def _clutter(self, phi: np.ndarray, r_cm: np.ndarray, seed: int) -> np.ndarray:
        """Static echoes that are no floor: the device's antenna coupling, a few room blobs per session."""
        device = np.random.default_rng([seed, stable_hash("coupling")])
        coupling = S.RADAR_COUPLING * np.exp(-(r_cm - r_cm.min()) / S.RADAR_COUPLING_CM) * (0.8 + 0.4 * device.random(phi.shape))
        rng = np.random.default_rng(self.scene.session_key)
        clutter = np.broadcast_to(coupling, np.broadcast_shapes(phi.shape, r_cm.shape))
        for _ in range(S.RADAR_CLUTTER_BLOBS):
            p0, r0 = rng.uniform(phi.min(), phi.max()), rng.uniform(60, r_cm.max())
            power = S.RADAR_CLUTTER_POWER * rng.exponential()
            clutter = clutter + power * np.exp(-0.5 * (((phi - p0) / 6.0) ** 2 + ((r_cm - r0) / 4.0) ** 2))
        return clutter

    def _banks(self, seed: int) -> None:
        rng = np.random.default_rng([seed, stable_hash("radar-bank")])
        t, p, r = self._out_shape
        bank = (t, p + BANK_PAD[0], r + BANK_PAD[1])
        corr = (0.0, *S.RADAR_SPECKLE_CORR_BINS)
        field = gaussian_field(rng, bank, corr) ** 2 + gaussian_field(rng, bank, corr) ** 2
        speckle = field / field.mean()  # |complex Gaussian|^2: exponential, mean 1
        self.speckle = (1 - S.RADAR_SPECKLE + S.RADAR_SPECKLE * speckle).astype(np.float32)
        self.thermal = (rng.standard_normal(bank) * S.RADAR_NOISE_FLOOR + 0.5).astype(np.float32)

    def frame(self, t: float) -> np.ndarray:
        scene, water = self.scene, self.scene.surface.wet
        c = scene.col(t)
        wet = float(scene.wet_col[c]) if water is not None else 0.0
        fade = float(scene.fading[c])
        keep_spec = 1.0 - (water.spec_absorb * wet if water else 0.0)
        keep = 1.0 - (water.absorb * wet if water else 0.0)
        weights = np.array([keep_spec * fade, keep * fade * float(scene.rough_col[c]), keep * fade], np.float32)
        power = (weights @ self.templates).reshape(self._out_shape)
        power += self.clutter
        key = mix(t, self.salt)
        power *= bank_view(self.speckle, self._out_shape, key)
        power += bank_view(self.thermal, self._out_shape, key >> 40)
        np.clip(power, 0, 255, out=power)
        return power.astype(np.uint8).reshape(self.shape)


def make_renderer(
    modality: str, surface: str, task: str, shape: tuple[int, ...], seed: int, scene_seed: int | None, arena: dict | None = None
) -> LidarRenderer | RadarRenderer:
    """Build the per-session renderer of one sensor (the costly part: do it once)."""
    model = get_surface(task, surface)
    scene = shared_scene(model, default_scene_seed(task, surface, seed) if scene_seed is None else scene_seed)
    if modality == "lidar":
        return LidarRenderer(scene, shape, seed)
    if modality == "radar":
        return RadarRenderer(scene, shape, seed, arena)
    raise ConfigError(f"modality {modality!r}: the simulator renders 'lidar' or 'radar'")


def render_frames(
    modality: str,
    surface: str,
    task: str,
    t_seconds: np.ndarray,
    shape: tuple[int, ...],
    seed: int,
    scene_seed: int | None = None,
) -> np.ndarray:
    """Frames of one simulated sensor at session times t_seconds: (len(t), *shape), uint16/uint8."""
    renderer = make_renderer(modality, surface, task, shape, seed, scene_seed)
    dtype = np.uint16 if modality == "lidar" else np.uint8
    out = np.empty((len(t_seconds), *renderer.shape), dtype)
    for i, t in enumerate(np.asarray(t_seconds, dtype=float)):
        out[i] = renderer.frame(float(t))
    return out
