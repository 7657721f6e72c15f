"""Sensors that hand out frames at a chosen rate without rendering them each time.

`ReplaySensor` repeats frames held in memory (rendered once by the simulator, say), so
the recorder and writer can be driven at any rate while reading costs nothing: the
benchmarks' replay and paced runs, and the tests' fake sensor (tests/helpers/capture_fakes.py).
`PacedSensor` hands on another sensor's frames no faster than a multiple of its nominal
rate. Both pace on absolute deadlines (`Pacer`), so a late frame does not push later
ones back.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator, Sequence
from itertools import islice

import numpy as np

from saeda_collect.config import SensorConfig
from saeda_collect.devices.base import Frame, Sensor, SensorInfo, StreamStats

# Waits shorter than this are skipped: at thousands of frames per second they cost more than they save.
MIN_SLEEP_S = 0.001


class Pacer:
    """Deadlines 1 / rate apart from the first `wait()`, kept absolute: no drift, and frames
    that fell behind follow at once until they are back on time. rate None: no waiting."""

    def __init__(self, rate: float | None, stop: threading.Event) -> None:
        self.period_s = None if rate is None else 1.0 / rate
        self.stop = stop
        self._t0: float | None = None
        self._waits = 0

    def wait(self) -> bool:
        """Until the next deadline (or within MIN_SLEEP_S of it); False once `stop` is set."""
        if self.period_s is not None:
            now = time.monotonic()
            if self._t0 is None:
                self._t0 = now
            ahead = self._t0 + self._waits * self.period_s - now
            self._waits += 1
            if ahead > MIN_SLEEP_S:
                return not self.stop.wait(ahead)
        return not self.stop.is_set()


class ReplaySensor(Sensor):
    """`frames` (arrays of info.shape and info.dtype) handed out in a loop, stamped on the way out.

    speed: paced at that multiple of info.fps (None: as fast as they are taken).
    n_frames: the stream ends after that many (None: at stop()). The counter is the frame
    index, kept across reopen; frame i of a stream is due i / (fps * speed) after it began.
    """

    def __init__(
        self,
        config: SensorConfig,
        info: SensorInfo,
        frames: Sequence[np.ndarray],
        *,
        speed: float | None = 1.0,
        n_frames: int | None = None,
    ) -> None:
        super().__init__(config)
        if not frames:
            raise ValueError(f"sensors.{config.name}: a replay needs at least one frame")
        self._info, self._frames = info, list(frames)
        self.speed, self.n_frames = speed, n_frames
        self._stop = threading.Event()
        self._next = 0

    @classmethod
    def rendered_by(cls, source: Sensor, n: int = 64, *, speed: float | None = None) -> ReplaySensor:
        """A replay of the first `n` frames of `source`, which is opened, streamed and closed here."""
        with source:
            source.start()
            frames = [frame.data for frame in islice(source.frames(), n)]
            source.stop()
            info = source.info()
        return cls(source.config, info, frames, speed=speed)

    def open(self) -> None: ...

    def start(self) -> None:
        self._stop.clear()

    def frames(self) -> Iterator[Frame]:
        pacer = Pacer(None if self.speed is None else self._info.fps * self.speed, self._stop)
        while (self.n_frames is None or self._next < self.n_frames) and pacer.wait():
            index = self._next
            self._next += 1
            yield Frame(self._frames[index % len(self._frames)], time.monotonic_ns(), index)

    def stop(self) -> None:
        self._stop.set()

    def close(self) -> None:
        self._stop.set()

    def info(self) -> SensorInfo:
        return self._info


class PacedSensor(Sensor):
    """The frames of `source` (an unthrottled simulator, say) handed on no faster than
    `speed` times its nominal rate; stamps are the source's."""

    def __init__(self, source: Sensor, speed: float) -> None:
        super().__init__(source.config)
        self.source, self.speed = source, speed
        self._stop = threading.Event()

    def open(self) -> None:
        self.source.open()

    def start(self) -> None:
        self._stop.clear()
        self.source.start()

    def frames(self) -> Iterator[Frame]:
        pacer = Pacer(self.source.config.fps * self.speed, self._stop)
        for frame in self.source.frames():
            if not pacer.wait():
                return
            yield frame

    def stop(self) -> None:
        self._stop.set()
        self.source.stop()

    def close(self) -> None:
        self._stop.set()
        self.source.close()

    def info(self) -> SensorInfo:
        return self.source.info()

    def stats(self) -> StreamStats:
        return self.source.stats()
