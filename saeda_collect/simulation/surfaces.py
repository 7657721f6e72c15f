"""Every parameter of the simulated rig, documented, in one place.

The simulator renders a shared latent scene (see `scene.py`) through two sensor
models (see `render.py`). Everything a surface changes lives here:

- `LidarLook`: the geometry the HPS-3D-like lidar resolves (boards, tiles,
  carpet pile, leather wrinkles) and how often it loses returns.
- `RadarLook`: how the Walabot-like radar sees the material (reflectivity,
  diffuse backscatter from roughness, the echo of the sub-floor through the
  covering layer).
- `Wetness`: water patches: specular for the lidar (lost returns, smoother
  surface), absorbing for the radar (the return drops).
- `SessionSpread`: how much two sessions of the same surface differ, so a model
  must generalise across sessions instead of memorising one.

Values are physically motivated, then tuned with `tools/calibrate_simulator.py`
so that lidar wins on floor types and radar wins on sandpaper roughness, as in
the paper. Lengths are millimetres unless a name says otherwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from saeda_collect.devices.hps3d.protocol import INVALID_LOW_AMPLITUDE, INVALID_SATURATED
from saeda_collect.errors import LabelError
from saeda_collect.tasks import FLOOR, SANDPAPER, get_task

# --- rig geometry ---------------------------------------------------------------------
FLOOR_DISTANCE_MM = 360.0  # paper: sensors 36 cm above the floor
SANDPAPER_DISTANCE_MM = 250.0  # paper: PMMA support 25 cm from the sensors
LIDAR_FOV_DEG = (32.0, 76.0)  # HPS-3D160 field of view, rows x columns
FLOOR_ROWS = 60  # cross-track rows of the latent floor map (the HPS-3D160 rows)
FLOOR_LENGTH_PX = 4096  # along-track length of the latent floor map before it wraps
VIEW_COLS = 160  # columns of the lidar view the shared summaries (wetness, roughness) use

# --- lidar device model ---------------------------------------------------------------
LIDAR_LOW_AMPLITUDE = INVALID_LOW_AMPLITUDE  # HPS-3D invalid code: return too weak (water, dark pile)
LIDAR_SATURATED = INVALID_SATURATED  # HPS-3D invalid code: return too strong (specular spot)
LIDAR_SPOT_DEG = 6.0  # half-angle around the specular direction where gloss saturates

# --- radar device model (power image, 0..255) ------------------------------------------
RADAR_RANGE_SIGMA_CM = 2.5  # range blur: the Walabot's few-cm range resolution
RADAR_BEAM_DEG = 5.0  # angular blur of the array (adds to every lobe width)
RADAR_SCALE = 900.0  # power -> uint8 counts (a tiles floor peaks near 230)
RADAR_NOISE_FLOOR = 5.0  # additive thermal noise, counts (1 sigma, clipped at 0)
RADAR_SPECKLE = 0.85  # 0: no speckle, 1: fully developed (exponential) speckle
RADAR_SPECKLE_CORR_BINS = (1.5, 1.0)  # speckle correlation, phi x R bins
RADAR_COUPLING = 0.45  # direct antenna coupling at the nearest range bins (power)
RADAR_COUPLING_CM = 3.0  # its decay length in range
RADAR_CLUTTER_BLOBS = 0  # static multipath blobs per session (robot body, furniture)
RADAR_CLUTTER_POWER = 0.01  # their mean power
RADAR_FADING_SD = 0.12  # log-sd of slow multipath fading along the track


@dataclass(frozen=True)
class LidarLook:
    """What the lidar sees of a surface (heights are towards the sensor)."""

    lift_mm: float = 0.0  # top of the covering above the reference floor (pile, boards)
    plank_mm: float = 0.0  # width of boards laid along the travel direction (0: none)
    plank_len_mm: float = 1200.0  # board length; board ends are staggered joints
    tile_mm: float = 0.0  # tile edge (0: no tile grid)
    joint_mm: float = 0.0  # width of the plank gap or grout line
    joint_depth_mm: float = 0.0  # how far the gap or grout sits below the surface
    step_mm: float = 0.0  # rms height offset between neighbouring boards or tiles
    rough_mm: float = 0.0  # rms fine roughness (wood grain, carpet fibres)
    rough_len_mm: tuple[float, float] = (3.0, 3.0)  # its correlation, across x along travel
    wave_mm: float = 0.0  # rms low-frequency undulation (leather wrinkles, pile waves)
    wave_len_mm: float = 60.0  # its correlation length
    noise_mm: float = 2.0  # temporal ranging noise, 1 sigma
    dropout: float = 2e-4  # chance per pixel and frame of a low-amplitude return (dry)
    gloss: float = 0.0  # chance per frame that a pixel in the specular spot saturates


@dataclass(frozen=True)
class RadarLook:
    """What the radar sees of a surface (powers are relative to a perfect mirror)."""

    specular: float  # normal-incidence power reflectivity |Gamma|^2 of the material
    diffuse: float  # diffuse backscatter (grows with roughness and fibre volume)
    diffuse_exp: float = 2.0  # cos^n fall-off of the diffuse lobe away from the normal
    spec_width_deg: float = 3.0  # specular lobe width (rms slope of the surface)
    layer_mm: float = 0.0  # covering the wave crosses before the sub-floor echoes
    layer_eps: float = 2.5  # its relative permittivity (echo delay = layer * sqrt(eps))
    subsurface: float = 0.0  # power of the sub-floor echo through the covering


@dataclass(frozen=True)
class Wetness:
    """Water on the surface: patches that the lidar loses and the radar absorbs in."""

    coverage: float = 0.45  # mean fraction of the floor under standing water (puddles)
    damp: float = 0.3  # wetness of the film between the puddles (0 dry .. 1 like a puddle)
    patch_mm: float = 40.0  # correlation length of the puddles
    loss: float = 0.5  # chance a lidar pixel over water returns nothing (specular film)
    smoothing: float = 0.5  # fraction of the relief the film fills in
    film_mm: float = 1.0  # film thickness (raises the surface)
    absorb: float = 0.90  # share of diffuse and sub-floor power the water absorbs
    spec_absorb: float = 0.85  # share of specular power lost (60 GHz absorption)


@dataclass(frozen=True)
class SessionSpread:
    """Session-to-session variation of one surface (drawn from the scene seed)."""

    height_sd_mm: float = 2.5  # mounting height / floor level between sessions
    speed_mm_s: tuple[float, float] = (180.0, 320.0)  # robot speed range
    texture_sd: float = 0.15  # log-sd of every relief amplitude (board batches, wear)
    radar_gain_sd: float = 0.25  # log-sd of the radar's overall gain (temperature, mount)
    coverage_sd: float = 0.08  # sd of the wet coverage
    angle_deg: float = 0.0  # sandpaper: the sheet's tilt, uniform in +-angle_deg
    jitter_mm: float = 1.0  # within-session height jitter (suspension, floor waves)
    tilt_deg: float = 0.4  # within-session roll jitter
    roughness_sd: float = 0.0  # sandpaper: log-sd of the effective roughness per sheet
    albedo_sd: float = 0.1  # log-sd of the lidar return amplitude (dye, dust): scales its losses


@dataclass(frozen=True)
class Surface:
    task: str
    label: str
    distance_mm: float  # sensor to reference surface
    lidar: LidarLook
    radar: RadarLook
    wet: Wetness | None = None
    static: bool = False  # True: the sensors do not move (sandpaper on its support)
    roughness_um: float | None = None  # sandpaper only
    spread: SessionSpread = field(default_factory=SessionSpread)


# --- floor surfaces --------------------------------------------------------------------
_FLOOR_LOOKS: dict[str, tuple[LidarLook, RadarLook]] = {
    "wooden_floor": (
        LidarLook(
            lift_mm=2.0,
            plank_mm=140.0,
            joint_mm=3.0,
            joint_depth_mm=3.0,
            step_mm=0.8,
            rough_mm=0.35,
            rough_len_mm=(2.0, 40.0),
            wave_mm=0.3,
            wave_len_mm=300.0,
            noise_mm=1.4,
            dropout=2e-4,
            gloss=0.02,
        ),
        RadarLook(specular=0.12, diffuse=0.022, spec_width_deg=3.0, layer_mm=15.0, layer_eps=2.0, subsurface=0.035),
    ),
    "tiles": (
        LidarLook(
            lift_mm=1.0, tile_mm=300.0, joint_mm=6.0, joint_depth_mm=2.5, step_mm=0.5, rough_mm=0.08, noise_mm=1.2, dropout=1e-4, gloss=0.05
        ),
        RadarLook(specular=0.17, diffuse=0.018, spec_width_deg=2.5, layer_mm=10.0, layer_eps=6.0, subsurface=0.02),
    ),
    "thin_carpet": (
        LidarLook(lift_mm=6.0, rough_mm=1.2, rough_len_mm=(2.5, 2.5), wave_mm=0.5, wave_len_mm=80.0, noise_mm=2.0, dropout=8e-4),
        RadarLook(specular=0.05, diffuse=0.055, spec_width_deg=8.0, layer_mm=6.0, layer_eps=1.5, subsurface=0.07),
    ),
    "thick_carpet": (
        LidarLook(lift_mm=20.0, rough_mm=4.0, rough_len_mm=(3.5, 3.5), wave_mm=1.5, wave_len_mm=60.0, noise_mm=3.4, dropout=2e-3),
        RadarLook(specular=0.045, diffuse=0.065, spec_width_deg=10.0, layer_mm=18.0, layer_eps=1.3, subsurface=0.05),
    ),
    "leather": (
        LidarLook(lift_mm=2.0, rough_mm=0.12, wave_mm=1.6, wave_len_mm=30.0, noise_mm=1.4, dropout=2e-4, gloss=0.04),
        RadarLook(specular=0.12, diffuse=0.024, spec_width_deg=4.0, layer_mm=2.0, layer_eps=3.0, subsurface=0.05),
    ),
}
_WET_OF = {"wet_wooden_floor": "wooden_floor", "wet_tiles": "tiles", "wet_leather": "leather"}


def _floor_surface(label: str) -> Surface:
    dry = _WET_OF.get(label, label)
    lidar, radar = _FLOOR_LOOKS[dry]
    wet = Wetness() if label in _WET_OF else None
    return Surface("floor", label, FLOOR_DISTANCE_MM, lidar, radar, wet)


# --- sandpaper ---------------------------------------------------------------------------
# Radar: diffuse backscatter grows with the grit's roughness (Rayleigh-like, linear over
# 9-60 um once scaled by an effective gain); specular falls as the sheet gets rougher.
SAND_RADAR_DIFFUSE_PER_UM = 0.003
SAND_RADAR_SPECULAR = 0.08  # PMMA + paper backing at normal incidence, fine grit
SAND_RADAR_SPECULAR_LOSS_PER_UM = 0.006  # relative specular loss per um of roughness
# Lidar: ~1 cm precision cannot see microns; only amplitude statistics hint at them:
# fine grit is glossier (more saturated and low-amplitude pixels), rough grit diffuse.
SAND_LIDAR_DROPOUT = 0.05  # low-amplitude chance at zero roughness
SAND_LIDAR_DROPOUT_UM = 30.0  # e-folding roughness of that chance
SAND_LIDAR_GLOSS = 0.5  # saturation chance in the specular spot at zero roughness
SAND_LIDAR_NOISE_MM = 2.0  # ranging noise (roughness changes it by a tiny amount)
SAND_SPREAD = SessionSpread(
    height_sd_mm=3.0,
    speed_mm_s=(0.0, 0.0),
    texture_sd=0.1,
    radar_gain_sd=0.06,
    coverage_sd=0.0,
    angle_deg=8.0,
    jitter_mm=0.3,
    tilt_deg=0.1,
    roughness_sd=0.03,
    albedo_sd=0.12,
)


def _sandpaper_surface(grit: str) -> Surface:
    um = SANDPAPER.target(grit)
    lidar = LidarLook(
        rough_mm=0.02,
        noise_mm=SAND_LIDAR_NOISE_MM,
        dropout=SAND_LIDAR_DROPOUT * math.exp(-um / SAND_LIDAR_DROPOUT_UM),
        gloss=SAND_LIDAR_GLOSS * math.exp(-um / SAND_LIDAR_DROPOUT_UM),
    )
    radar = RadarLook(
        specular=SAND_RADAR_SPECULAR * (1 - SAND_RADAR_SPECULAR_LOSS_PER_UM * um),
        diffuse=SAND_RADAR_DIFFUSE_PER_UM * um,
        diffuse_exp=1.5,
        spec_width_deg=2.0,
        layer_mm=5.0,
        layer_eps=2.6,
        subsurface=0.02,
    )
    return Surface("sandpaper", grit, SANDPAPER_DISTANCE_MM, lidar, radar, static=True, roughness_um=um, spread=SAND_SPREAD)


def get_surface(task: str, label: str) -> Surface:
    """The surface model of one label of a task (LabelError names the label if unknown)."""
    get_task(task).check_label(label)
    if task == FLOOR.name:
        return _floor_surface(label)
    if task == SANDPAPER.name:
        return _sandpaper_surface(label)
    raise LabelError(f"task {task!r} has no simulated surfaces; simulate one of: floor, sandpaper")


def with_changes(surface: Surface, **changes: object) -> Surface:
    """A copy of a surface with some fields replaced (for calibration experiments)."""
    return replace(surface, **changes)
