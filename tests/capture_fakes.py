"""A small fake Sensor for recorder tests: exact timing and faults, no simulator, no hardware."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import numpy as np

from saeda_collect.config import RigConfig, SensorConfig
from saeda_collect.devices.base import Frame, Sensor, SensorInfo, StreamStats
from saeda_collect.errors import DeviceError, DeviceNotFoundError


class FakeSensor(Sensor):
    """Frames of `shape` at `fps` (as fast as possible with throttle=False), up to `n_frames`.

    `unplug_at_s` raises DeviceError that long after start; reopening fails
    until `unplug_for_s` has passed since the unplug.
    """

    def __init__(self, name: str, fps: float, shape=(4, 6), dtype="uint16", *, n_frames=None,
                 unplug_at_s=None, unplug_for_s=0.0, reconnect_s=10.0, drops_every=0, throttle=True) -> None:
        super().__init__(SensorConfig(name, "fake", fps, {"reconnect_s": reconnect_s}))
        self._info = SensorInfo("fake", name, "1", tuple(shape), dtype, fps, "arrival")
        self.n_frames, self.throttle = n_frames, throttle
        self.unplug_at_s, self.unplug_for_s = unplug_at_s, unplug_for_s
        self.drops_every = drops_every
        self._stop = threading.Event()
        self._count = 0
        self._drops = 0
        self._unplugged_at: float | None = None
        self._t0 = 0.0
        self.opens = 0

    def open(self) -> None:
        if self._unplugged_at is not None and time.monotonic() - self._unplugged_at < self.unplug_for_s:
            raise DeviceNotFoundError(f"{self.config.name}: unplugged")
        self.opens += 1

    def start(self) -> None:
        self._stop.clear()
        if self._t0 == 0.0:
            self._t0 = time.monotonic()

    def frames(self) -> Iterator[Frame]:
        data = np.zeros(self._info.shape, self._info.dtype)
        period = 1.0 / self._info.fps
        next_t = time.monotonic()
        while not self._stop.is_set():
            if self.n_frames is not None and self._count >= self.n_frames:
                return
            if self.unplug_at_s is not None and self._unplugged_at is None and time.monotonic() - self._t0 >= self.unplug_at_s:
                self._unplugged_at = time.monotonic()
                raise DeviceError(f"{self.config.name}: device vanished")
            if self.throttle:
                next_t += period
                if self._stop.wait(max(0.0, next_t - time.monotonic())):
                    return
            self._count += 1
            if self.drops_every and self._count % self.drops_every == 0:
                self._drops += 1
                continue
            data = np.full(self._info.shape, self._count % 1000, self._info.dtype)
            yield Frame(data, time.monotonic_ns(), self._count)

    def stop(self) -> None:
        self._stop.set()

    def close(self) -> None:
        self._stop.set()

    def info(self) -> SensorInfo:
        return self._info

    def stats(self) -> StreamStats:
        return StreamStats(device_drops=self._drops, discarded_bytes=7 * self._drops)  # as if each lost frame left noise


def fake_rig(sensors: dict[str, FakeSensor]) -> RigConfig:
    return RigConfig("fake-rig", {n: SensorConfig(n, "simulated", s.config.fps) for n, s in sensors.items()})


def fake_pair(**kwargs) -> dict[str, FakeSensor]:
    return {"radar": FakeSensor("radar", 8, (5, 7), "uint8", **kwargs), "lidar": FakeSensor("lidar", 17, (6, 16), "uint16")}


def take_then_stop(sensor: Sensor, n: int) -> list[Frame]:
    """The first n frames of a started sensor, then stop() and drain the stream to its end:
    the device thread may queue a frame or two more before stop() reaches it (a loaded
    host), and those are drained (the recorder keeps them) but not returned."""
    frames = []
    for frame in sensor.frames():
        frames.append(frame)
        if len(frames) == n:
            sensor.stop()
    return frames[:n]
