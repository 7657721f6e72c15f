"""One thread per sensor: iterate its frames, hand them on, never wait on disk.

Each frame takes one of the sensor's queue slots (`put_nowait` semantics): when
the writer has fallen behind and no slot is free, the frame is dropped and
counted, so a slow disk shows up as `queue_drops` rather than as frames the
driver lost while we blocked. Messages go into the recorder's one inbox:

    ("frame", sensor, Frame)     holds a slot until the writer releases it
    ("event", sensor, dict)      kind, t_s, detail, ... (unplug, reconnect, lost)
    ("gap", sensor, dict)        start_s, end_s (None while still open), reason
    ("done", sensor, None)       the thread has ended

On a DeviceError the thread records an unplug and retries close/open/start
until `reconnect_s` (sensor option, default 10 s) runs out.
"""

from __future__ import annotations

import queue
import threading
import time
from dataclasses import astuple, dataclass, field
from typing import Any

from saeda_collect.devices.base import Sensor, StreamStats
from saeda_collect.errors import DeviceError

FRAME, EVENT, GAP, DONE = "frame", "event", "gap", "done"
DEFAULT_RECONNECT_S = 10.0
RETRY_S = 0.2  # wait between reconnect attempts


@dataclass
class _Counts:
    """Driver counters over every connection of this capture (a reopen may reset them)."""

    banked: StreamStats = field(default_factory=StreamStats)
    at_open: StreamStats = field(default_factory=StreamStats)
    connected: bool = False


def _plus(a: StreamStats, b: StreamStats, sign: int = 1) -> StreamStats:
    return StreamStats(*(x + sign * y for x, y in zip(astuple(a), astuple(b), strict=True)))


class SensorReader(threading.Thread):
    """Reads one started sensor until `stop` is set, the device ends, or it is lost."""

    def __init__(self, name: str, sensor: Sensor, inbox: queue.SimpleQueue, *, slots: int, stop: threading.Event, start_ns: int) -> None:
        super().__init__(name=f"saeda-reader-{name}", daemon=True)
        self.sensor_name = name
        self.sensor = sensor
        self.inbox = inbox
        self.slots = threading.BoundedSemaphore(slots)
        self.stop = stop
        self.start_ns = start_ns
        self.reconnect_s = float(sensor.config.get("reconnect_s", DEFAULT_RECONNECT_S))
        self.queue_drops = 0  # written by this thread only
        self._counts = _Counts()
        self._lock = threading.Lock()

    def elapsed_s(self) -> float:
        return (time.monotonic_ns() - self.start_ns) / 1e9

    def stats(self) -> StreamStats:
        """Device drops and CRC errors summed over every connection so far."""
        with self._lock:
            if not self._counts.connected:
                return self._counts.banked
            return _plus(self._counts.banked, _plus(self.sensor.stats(), self._counts.at_open, -1))

    @property
    def connected(self) -> bool:
        return self._counts.connected

    def mark_started(self) -> None:
        """Call once the sensor is started, before `start()`ing this thread."""
        with self._lock:
            self._counts.at_open = self.sensor.stats()
            self._counts.connected = True

    def _disconnected(self) -> None:
        with self._lock:
            self._counts.banked = _plus(self._counts.banked, _plus(self.sensor.stats(), self._counts.at_open, -1))
            self._counts.connected = False

    def run(self) -> None:
        try:
            while not self.stop.is_set():
                try:
                    self._stream()
                    return  # frames() ended: stop requested, or the device has no more
                except DeviceError as err:
                    if self.stop.is_set() or not self._reconnect(err):
                        return
        except Exception as err:  # a driver bug must not vanish with its thread
            self._post(EVENT, {"kind": "error", "t_s": self.elapsed_s(), "detail": f"{type(err).__name__}: {err}"})
        finally:
            self.inbox.put((DONE, self.sensor_name, None))

    def _stream(self) -> None:
        put, acquire = self.inbox.put, self.slots.acquire
        for frame in self.sensor.frames():
            if acquire(blocking=False):
                put((FRAME, self.sensor_name, frame))
            else:
                self.queue_drops += 1
                time.sleep(0)  # hand the GIL to the writer that is behind, rather than spin on it
            if self.stop.is_set():
                break

    def _reconnect(self, err: DeviceError) -> bool:
        """Reopen until it works (True) or `reconnect_s` has passed (False)."""
        t0 = self.elapsed_s()
        self._disconnected()
        self._post(EVENT, {"kind": "unplug", "t_s": t0, "detail": str(err)})
        deadline = time.monotonic() + self.reconnect_s
        last = err
        while not self.stop.is_set():
            try:
                self.sensor.close()
                self.sensor.open()
                self.sensor.start()
            except DeviceError as again:
                last = again
                if time.monotonic() >= deadline or self.stop.wait(RETRY_S):
                    break
                continue
            self.mark_started()
            t1 = self.elapsed_s()
            self._post(EVENT, {"kind": "reconnect", "t_s": t1, "detail": f"back after {t1 - t0:.2f} s"})
            self._post(GAP, {"start_s": t0, "end_s": t1, "reason": f"unplug: {err}"})
            return True
        if self.stop.is_set():
            self._post(GAP, {"start_s": t0, "end_s": None, "reason": f"unplug: {err}"})
            return False
        self._post(EVENT, {"kind": "lost", "t_s": self.elapsed_s(), "detail": f"no reconnect within {self.reconnect_s:g} s: {last}"})
        self._post(GAP, {"start_s": t0, "end_s": None, "reason": f"unplug: {err}"})
        return False

    def _post(self, kind: str, payload: dict[str, Any]) -> None:
        self.inbox.put((kind, self.sensor_name, payload))
