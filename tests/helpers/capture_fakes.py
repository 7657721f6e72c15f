"""A small fake Sensor for recorder tests (exact timing and faults, no simulator, no
hardware), and helpers that drive any sensor's stream."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from saeda_collect.config import RigConfig, SensorConfig
from saeda_collect.devices.base import Frame, Sensor, SensorInfo, StreamStats
from saeda_collect.errors import DeviceError, DeviceNotFoundError
from saeda_collect.session.writer import SessionWriter
from saeda_collect.simulation.replay import ReplaySensor

VARIANTS = 16  # distinct frames the fake cycles through
NOISE_PER_DROP = 7  # bytes each lost frame leaves behind (StreamStats.discarded_bytes)
MAX_FRAMES_AFTER_STOP = 100  # a driver's queue (the Walabot's holds 64) plus one read's batch
HANG_S = 30.0  # bounds a stream that never ends; far above any healthy test's time


class FakeSensor(ReplaySensor):
    """Frames of `shape` at `fps` (as fast as taken with throttle=False), up to `n_frames`.

    Faults on cue: the first frame due `unplug_at_s` or later into the stream (counter / fps)
    raises DeviceError instead, and reopening fails until `unplug_for_s` has passed since;
    every `drops_every`-th frame is lost on the device (a device drop).
    """

    def __init__(
        self,
        name: str,
        fps: float,
        shape=(4, 6),
        dtype="uint16",
        *,
        n_frames=None,
        unplug_at_s=None,
        unplug_for_s=0.0,
        reconnect_s=10.0,
        drops_every=0,
        throttle=True,
    ) -> None:
        info = SensorInfo("fake", name, "1", tuple(shape), dtype, fps, "arrival")
        frames = [np.full(shape, k, dtype) for k in range(VARIANTS)]
        config = SensorConfig(name, "fake", fps, {"reconnect_s": reconnect_s})
        super().__init__(config, info, frames, speed=1.0 if throttle else None, n_frames=n_frames)
        self.unplug_at_s, self.unplug_for_s, self.drops_every = unplug_at_s, unplug_for_s, drops_every
        self._unplugged_at: float | None = None
        self._drops = 0
        self.opens = 0

    def open(self) -> None:
        if self._unplugged_at is not None and time.monotonic() - self._unplugged_at < self.unplug_for_s:
            raise DeviceNotFoundError(f"{self.config.name}: unplugged")
        self.opens += 1

    def frames(self) -> Iterator[Frame]:
        for frame in super().frames():
            if self._unplug_due(frame.counter):
                self._unplugged_at = time.monotonic()
                raise DeviceError(f"{self.config.name}: device vanished")
            if self.drops_every and (frame.counter + 1) % self.drops_every == 0:
                self._drops += 1
                continue
            yield frame

    def _unplug_due(self, counter: int) -> bool:
        return self.unplug_at_s is not None and self._unplugged_at is None and counter / self.info().fps >= self.unplug_at_s

    def stats(self) -> StreamStats:
        return StreamStats(device_drops=self._drops, discarded_bytes=NOISE_PER_DROP * self._drops)


class StubbornSensor(FakeSensor):
    """A FakeSensor whose stop() and close() do their work, then raise: a driver whose device
    answers the stop with an error (over two lines, as some SDK errors are)."""

    def stop(self) -> None:
        super().stop()
        raise DeviceError(f"{self.config.name}: stop not acknowledged\n(device busy)")

    def close(self) -> None:
        super().close()
        raise DeviceError(f"{self.config.name}: port already closed")


def fake_rig(sensors: dict[str, FakeSensor]) -> RigConfig:
    return RigConfig("fake-rig", {n: SensorConfig(n, "simulated", s.config.fps) for n, s in sensors.items()})


def fake_pair(**kwargs) -> dict[str, FakeSensor]:
    return {"radar": FakeSensor("radar", 8, (5, 7), "uint8", **kwargs), "lidar": FakeSensor("lidar", 17, (6, 16), "uint16")}


def stream_until_stopped(sensor: Sensor, n: int) -> list[Frame]:
    """Every frame of a started sensor's stream, stop() called once n have come: the n and
    the frame or two more the device thread may queue before stop() reaches it (a loaded host).

    Fails (rather than hangs) when the stream runs on: over MAX_FRAMES_AFTER_STOP frames
    after stop(), or still going HANG_S after it."""
    frames: list[Frame] = []
    deadline = None
    for frame in sensor.frames():
        frames.append(frame)
        if len(frames) == n:
            sensor.stop()
            deadline = time.monotonic() + HANG_S
        if deadline is not None:
            assert len(frames) - n <= MAX_FRAMES_AFTER_STOP, "frames() went on after stop()"
            assert time.monotonic() < deadline, f"frames() still going {HANG_S:g} s after stop()"
    return frames


def take_then_stop(sensor: Sensor, n: int) -> list[Frame]:
    """The first n frames of a started sensor, then stop() and drain the stream to its end
    (the recorder keeps the drained frames; they are not returned)."""
    return stream_until_stopped(sensor, n)[:n]


def frames_after_stop_from_another_thread(sensor: Sensor, after: int) -> int:
    """Once a started sensor has yielded `after` frames, call its stop() from another thread
    while this one goes on iterating; returns how many frames came after stop() returned.

    Fails (rather than hangs) when frames() runs on: over MAX_FRAMES_AFTER_STOP frames after
    stop() returned, or a stream still going after HANG_S.
    """
    returned = threading.Event()

    def stop() -> None:
        sensor.stop()
        returned.set()

    stopper = threading.Thread(target=stop, name="test-stopper", daemon=True)
    deadline = time.monotonic() + HANG_S
    seen = late = 0
    for _ in sensor.frames():
        seen += 1
        late += returned.is_set()
        if seen == after:
            stopper.start()
        assert late <= MAX_FRAMES_AFTER_STOP, "frames() went on after stop() returned"
        assert time.monotonic() < deadline, f"frames() still going {HANG_S:g} s on"
    assert seen >= after, f"the stream ended by itself after {seen} frames"
    stopper.join(HANG_S)
    assert returned.is_set(), "stop() did not return"
    return late


def killed_session(out: Path, seconds: int = 3) -> Path:
    """A session of fake_pair() written through the real writer and left as a kill leaves it:
    status "recording", the arrays grown ahead of the chunks on disk."""
    sensors = fake_pair()
    infos = {n: s.info() for n, s in sensors.items()}
    writer = SessionWriter(out, rig=fake_rig(sensors), sensors=infos, task="floor", label="tiles")
    t0 = writer.record.clock.start_monotonic_ns
    for name, info in infos.items():
        for i in range(int(info.fps * seconds)):
            writer.add(name, Frame(np.full(info.shape, i % 200, info.dtype), t0 + 1 + int(i * 1e9 / info.fps), i))
    writer.checkpoint()
    return writer.path
