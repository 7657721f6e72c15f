"""`SimulatedSensor`: a lidar or radar that renders a seeded surface (driver "simulated").

Options (SensorConfig fields): `surface` (a label of `task`, default its first),
or `route` ([[surface, seconds], ...]: the surfaces in turn, see route.py), `task` ("floor"), `seed` (sensor noise, default 0), `scene_seed` (the latent scene
both sensors of a session share; default derived from task, surface and seed),
`realtime` (True: paced at fps on monotonic deadlines without drift; False:
unthrottled), and fault injection for recorder tests: `unplug_at_s` +
`unplug_for_s` (frames() raises DeviceNotFoundError once that far into the
stream; open() fails until the outage is over, then the counter jumps over
the frames lost) and `drop_every` (every N-th counter value is skipped).
Frame i is the scene at t = i / fps, so frames are identical for the same
seeds whatever the pacing; the counter is the frame index.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Iterator

import numpy as np

from saeda_collect.config import SensorConfig, check_arena
from saeda_collect.devices.base import Frame, Sensor, SensorInfo, StreamStats
from saeda_collect.devices.hps3d.protocol import INVALID_MIN
from saeda_collect.devices.walabot.facts import DEFAULT_ARENA
from saeda_collect.errors import ConfigError, DeviceError, DeviceNotFoundError
from saeda_collect.simulation.render import make_renderer
from saeda_collect.simulation.route import make_route_renderer, route_from_legs
from saeda_collect.tasks import get_task

# modality -> (dtype, units, invalid_min): the simulator renders HPS-3D-like lidar and Walabot-like radar frames.
FRAME_SEMANTICS = {"lidar": ("uint16", "mm", INVALID_MIN), "radar": ("uint8", "power", None)}


class SimulatedSensor(Sensor):
    def __init__(self, config: SensorConfig) -> None:
        super().__init__(config)
        self.modality = config.modality
        if self.modality not in FRAME_SEMANTICS:
            raise ConfigError(f"sensors.{config.name}.modality: {self.modality!r}; the simulator renders 'lidar' or 'radar'")
        self.task = str(config.get("task", "floor"))
        self.surface = str(config.get("surface", get_task(self.task).labels[0]))
        get_task(self.task).check_label(self.surface)
        route = config.get("route")
        self.route = None if route is None else route_from_legs(route, self.task, f"sensors.{config.name}.route")
        self.seed = int(config.get("seed", 0))
        scene_seed = config.get("scene_seed")
        self.scene_seed = None if scene_seed is None else int(scene_seed)
        self.realtime = bool(config.get("realtime", True))
        self.unplug_at_s = config.get("unplug_at_s")
        self.unplug_for_s = float(config.get("unplug_for_s", 0.0))
        self.drop_every = int(config.get("drop_every", 0))
        self.shape = tuple(config.frame_shape())  # checked: arena and frame size, before anything is rendered
        self.arena = check_arena(dict(config.get("arena", DEFAULT_ARENA)), str(config.get("profile", "sensor")), f"sensors.{config.name}")
        self._renderer = None
        self._stop = threading.Event()
        self._opened = self._streaming = False
        self._t0_ns: int | None = None  # monotonic origin of frame 0 (kept across reconnects)
        self._next = 0  # next frame index
        self._outage_until_ns: int | None = None
        self._unplugged_once = False
        self._drops = 0

    def open(self) -> None:
        now = time.monotonic_ns()
        if self._outage_until_ns is not None and now < self._outage_until_ns:
            left = (self._outage_until_ns - now) / 1e9
            raise DeviceNotFoundError(f"simulated {self.modality} {self.config.name!r} is unplugged for {left:.2f} s more; retry later")
        if self._outage_until_ns is not None:
            self._resume_after_outage()
        if self._renderer is None:  # the costly precompute happens once per session
            if self.route is None:
                self._renderer = make_renderer(self.modality, self.surface, self.task, self.shape, self.seed, self.scene_seed, self.arena)
            else:
                self._renderer = make_route_renderer(
                    self.modality, self.route, self.task, self.shape, self.seed, self.scene_seed, self.arena
                )
        self._opened = True

    def _resume_after_outage(self) -> None:
        """Jump the counter over the frames the outage lost."""
        lost = math.ceil(self.unplug_for_s * self.config.fps)
        if self.realtime and self._t0_ns is not None:
            elapsed = (time.monotonic_ns() - self._t0_ns) / 1e9
            lost = max(lost, math.ceil(elapsed * self.config.fps) - self._next)
        self._next += lost
        self._outage_until_ns = None

    def start(self) -> None:
        if not self._opened:
            raise DeviceError(f"simulated {self.modality} {self.config.name!r}: start() before open(); open it first")
        self._stop.clear()
        self._streaming = True
        if self._t0_ns is None:
            self._t0_ns = time.monotonic_ns()

    def frames(self) -> Iterator[Frame]:
        if not self._streaming:
            raise DeviceError(f"simulated {self.modality} {self.config.name!r}: frames() before start()")
        period_ns = 1e9 / self.config.fps
        while not self._stop.is_set():
            index = self._next
            if self._unplug_due(index):
                self._unplug()
            self._next += 1
            if self.drop_every > 0 and (index + 1) % self.drop_every == 0:
                self._drops += 1
                continue
            if self.realtime and not self._wait_until(self._t0_ns + int(index * period_ns)):
                return
            data = self._renderer.frame(index / self.config.fps)
            yield Frame(data=data, stamp_ns=time.monotonic_ns(), counter=index)

    def frame_at(self, t_s: float) -> np.ndarray:
        """The frame at session time `t_s` (after open()), as `frames()` hands it out then."""
        if self._renderer is None:
            raise DeviceError(f"simulated {self.modality} {self.config.name!r}: frame_at() before open()")
        return self._renderer.frame(t_s)

    def _unplug_due(self, index: int) -> bool:
        return self.unplug_at_s is not None and not self._unplugged_once and index / self.config.fps >= float(self.unplug_at_s)

    def _unplug(self) -> None:
        self._unplugged_once = True
        self._opened = self._streaming = False
        self._outage_until_ns = time.monotonic_ns() + int(self.unplug_for_s * 1e9)
        raise DeviceNotFoundError(f"simulated {self.modality} {self.config.name!r} unplugged (fault injection at {self.unplug_at_s} s)")

    def _wait_until(self, deadline_ns: int) -> bool:
        """Sleep to an absolute monotonic deadline (no drift); False if stopped meanwhile."""
        delay = (deadline_ns - time.monotonic_ns()) / 1e9
        if delay > 0:
            return not self._stop.wait(delay)
        return not self._stop.is_set()

    def stop(self) -> None:
        self._stop.set()
        self._streaming = False

    def close(self) -> None:
        self.stop()
        self._opened = False

    def info(self) -> SensorInfo:
        dtype, units, invalid_min = FRAME_SEMANTICS[self.modality]
        return SensorInfo(
            model=f"simulated-{self.modality}",
            serial=f"SIM-{self.modality[0].upper()}{self.seed:08d}",
            firmware="sim-1",
            shape=self.shape,
            dtype=dtype,
            fps=float(self.config.fps),
            stamp_point="arrival",
            modality=self.modality,
            units=units,
            invalid_min=invalid_min,
        )

    def stats(self) -> StreamStats:
        return StreamStats(device_drops=self._drops)
