"""Rig TOML -> validated dataclasses.

The rig file is validated against `schemas/rig.schema.json`, whose per-driver option
lists are the one place that says which keys a sensor may hold; each error is a line
naming the file, the field and what was expected, all of them at once. `simulated_rig()` is the embedded default
used by `saeda capture --simulate` and `saeda demo`.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from saeda_collect.devices.hps3d import protocol as hps3d
from saeda_collect.devices.walabot import facts as walabot
from saeda_collect.errors import ConfigError
from saeda_collect.validation import schema_problems

# The most values one frame may hold, whatever gives its shape (a `shape` option or an
# arena's bins): the lidar's frame holds 9,600, a 3-D Walabot image of the default arena
# 40,992. A rig asking for more (60000 x 60000 asked the simulator for 26.8 GiB) is refused
# before any driver allocates it.
MAX_FRAME_VALUES = 1 << 20


@dataclass(frozen=True)
class SensorConfig:
    """One sensor of the rig. `options` keeps every driver-specific TOML field."""

    name: str
    driver: str
    fps: float
    options: dict[str, Any] = field(default_factory=dict)

    @property
    def modality(self) -> str:
        return self.options.get("modality", self.name)

    def get(self, key: str, default: Any = None) -> Any:
        return self.options.get(key, default)

    def frame_shape(self) -> tuple[int, ...]:
        """Shape of one frame as the driver delivers it; ConfigError for an arena that is not
        [min, max, resolution] with min < max and resolution > 0, or a frame over MAX_FRAME_VALUES."""
        if "shape" in self.options:
            shape = tuple(self.options["shape"])
        elif self.driver == "hps3d" or self.modality == "lidar":
            shape = hps3d.DEPTH_SHAPE
        else:
            profile = self.get("profile", "sensor")
            arena = check_arena(self.get("arena", walabot.DEFAULT_ARENA), profile, f"sensors.{self.name}")
            shape = arena_shape(arena, profile, self.get("image", "slice"))
        if math.prod(shape) > MAX_FRAME_VALUES:
            raise ConfigError(
                f"sensors.{self.name}: a frame of shape {list(shape)} holds {math.prod(shape)} values, "
                f"more than a frame may ({MAX_FRAME_VALUES}); fix shape or the arena (bins = (max - min) / res + 1)"
            )
        return shape


@dataclass(frozen=True)
class RigConfig:
    name: str
    sensors: dict[str, SensorConfig]
    source: str = "<embedded>"

    def to_dict(self) -> dict[str, Any]:
        """The rig as it would be written in TOML (stored in session attributes)."""
        return {
            "name": self.name,
            "sensors": {n: {"driver": s.driver, "fps": s.fps, **s.options} for n, s in self.sensors.items()},
        }


def bins(axis: list[float]) -> int:
    """Walabot bins per arena axis: (max - min) / res + 1."""
    lo, hi, res = axis
    return int(round((hi - lo) / res)) + 1


def arena_axes(profile: str) -> tuple[str, str, str]:
    """The arena axes of a Walabot profile, in the order of its 3-D image."""
    return ("x", "y", "z") if profile == "short_range_imaging" else ("theta", "phi", "r")


def check_arena(arena: dict[str, list[float]], profile: str, where: str) -> dict[str, list[float]]:
    """`arena` if each axis applies to `profile` and is [min, max, resolution] with min < max
    and resolution > 0 (a zero resolution divided by zero; max below min made no bins)."""
    stray = sorted(set(arena) - set(arena_axes(profile)))
    if stray:
        raise ConfigError(f"{where}.arena: axes {stray} do not apply to profile {profile!r}; use {list(arena_axes(profile))}")
    for axis, values in arena.items():
        lo, hi, res = values
        if not (res > 0 and hi > lo):  # also refuses NaN
            raise ConfigError(f"{where}.arena.{axis}: {values} must be [min, max, resolution] with min < max and resolution > 0")
    return arena


def arena_shape(arena: dict[str, list[float]], profile: str, image: str) -> tuple[int, ...]:
    """Raw image shape the Walabot SDK returns for this arena (checked: `check_arena`).

    Sensor profiles: a slice is [Phi][R], a 3-D image [Theta][Phi][R];
    short-range imaging uses X/Y/Z the same way.
    """
    try:
        full = tuple(bins(arena[a]) for a in arena_axes(profile))
    except KeyError as missing:
        raise ConfigError(f"arena: field {missing.args[0]} is required for profile {profile!r}") from missing
    return full if image == "3d" else full[1:]


def check_port(port: str, field: str) -> None:
    """Refuse a serial `port` other than a device path (/dev/ttyACM0, /dev/pts/3, COM3) or loop://.

    pyserial's serial_for_url opens any scheme:// it has a handler for: spy://...?file=PATH
    writes to PATH, socket:// and rfc2217:// connect out. A rig file is untrusted input.
    """
    scheme = port.split("://", 1)[0].lower() if "://" in port else None  # as serial_for_url reads it
    if scheme not in (None, "loop") or not port.isprintable():
        raise ConfigError(
            f"{field}: {port!r} is not a serial device path; give one such as /dev/ttyACM0 or COM3 (URL schemes other than loop:// are refused)"
        )


def rig_from_dict(data: dict[str, Any], source: str) -> RigConfig:
    problems = schema_problems(data, "rig", source)
    if problems:
        raise ConfigError("\n".join(problems))
    for name, spec in data["sensors"].items():
        if "port" in spec:
            check_port(spec["port"], f"{source}: sensors.{name}.port")
    sensors = {
        name: SensorConfig(
            name=name,
            driver=spec["driver"],
            fps=float(spec["fps"]),
            options={k: v for k, v in spec.items() if k not in ("driver", "fps")},
        )
        for name, spec in data["sensors"].items()
    }
    return RigConfig(name=data["name"], sensors=sensors, source=source)


def load_rig(path: str | Path) -> RigConfig:
    """Read and validate a rig TOML file."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError as err:
        raise ConfigError(f"{path}: rig file not found") from err
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: not valid TOML: {err}") from err
    return rig_from_dict(data, str(path))


def simulation_settings(rig: Mapping[str, Any]) -> dict[str, Any] | None:
    """What the simulated sensors of a stored rig config (session attrs "rig") rendered.

    {"seed": the seed `saeda capture --simulate --seed` took (every sensor's scene_seed),
    "surface": the surface or grit rendered, "route": [[surface, seconds], ...] of a
    `--route` capture (None otherwise)}: the simulator's truth, never a label; a value the
    sensors disagree on is None. None where no sensor is simulated.
    """
    simulated = [s for s in rig.get("sensors", {}).values() if s.get("driver") == "simulated"]
    if not simulated:
        return None
    settings = {}
    for key, option in (("seed", "scene_seed"), ("surface", "surface"), ("route", "route")):
        values = {json.dumps(s.get(option)) for s in simulated}
        settings[key] = json.loads(values.pop()) if len(values) == 1 else None
    return settings


def simulated_rig(seed: int = 0) -> RigConfig:
    """The embedded default rig: the design's radar and lidar, both simulated."""
    return rig_from_dict(
        {
            "name": "simulated-rig",
            "sensors": {
                "radar": {
                    "driver": "simulated",
                    "fps": walabot.NOMINAL_FPS,
                    "profile": "sensor",
                    "arena": walabot.DEFAULT_ARENA,
                    "seed": seed,
                    "scene_seed": seed,
                },
                # One scene_seed for both: the simulated sensors observe the same scene.
                "lidar": {"driver": "simulated", "fps": hps3d.NOMINAL_FPS, "seed": seed + 1, "scene_seed": seed},
            },
        },
        "<simulated rig>",
    )
