"""Record started sensors into one session: reader threads in, one writer out.

The thread that calls `Recorder.run()` is the only one that touches the
SessionWriter (single writer per array). Reader threads (capture/reader.py)
never wait on it: they drop and count frames when their queue slots are full.
The run ends when the duration is reached, `request_stop()` is called (the
SIGINT/SIGTERM handlers of `stop_on_signals` call it), the disk fills, or every
sensor has ended; in each case the sensors are stopped and the session is
finished with status "complete" and the reason in an event.
"""

from __future__ import annotations

import errno
import logging
import math
import queue
import shutil
import signal
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from saeda_collect.capture.disk import check_space
from saeda_collect.capture.reader import DONE, EVENT, FRAME, GAP, SensorReader
from saeda_collect.config import RigConfig
from saeda_collect.devices.base import Sensor
from saeda_collect.outputs import check_writable
from saeda_collect.records.session import Gap, SensorStats, SessionEvent
from saeda_collect.session.writer import ChunkWriteError, SessionWriter

log = logging.getLogger(__name__)

QUEUE_S = 2.0  # seconds of frames a sensor may have waiting for the writer
TICK_S = 0.05  # longest the writer waits for a message before checking the clock
UPDATE_S = 0.25  # live display refresh
CHECKPOINT_S = 5.0  # attributes (stats, events) stored this often while recording
JOIN_S = 5.0  # how long a stopped reader may take to return


@dataclass(frozen=True)
class SensorStatus:
    """What the live display shows for one sensor."""

    frames: int
    fps: float  # measured over the last update interval
    device_drops: int
    queue_drops: int
    crc_errors: int
    connected: bool


@dataclass(frozen=True)
class LiveStatus:
    elapsed_s: float
    duration_s: float | None
    bytes_written: int
    sensors: dict[str, SensorStatus]


@dataclass(frozen=True)
class CaptureResult:
    path: Path
    stop_reason: str
    elapsed_s: float
    stats: Mapping[str, SensorStats]
    events: tuple[SessionEvent, ...]
    bytes_written: int

    @property
    def disk_full(self) -> bool:
        return self.stop_reason == "disk_full"


class Recorder:
    """Records `sensors` (built, not opened) into a new session folder under `out_dir`."""

    def __init__(
        self,
        sensors: Mapping[str, Sensor],
        out_dir: str | Path,
        *,
        rig: RigConfig,
        task: str,
        label: str | None,
        duration_s: float | None,
        operator: str | None = None,
        note: str = "",
        queue_s: float = QUEUE_S,
        on_update: Callable[[LiveStatus], None] | None = None,
    ) -> None:
        self.sensors = dict(sensors)
        self.out_dir = Path(out_dir)
        self.session_args = {"rig": rig, "task": task, "label": label, "operator": operator, "note": note, "planned_duration_s": duration_s}
        self.duration_s = duration_s
        self.queue_s = queue_s
        self.on_update = on_update
        self._stop = threading.Event()
        self._stop_reason: str | None = None
        self._inbox: queue.SimpleQueue = queue.SimpleQueue()
        self._readers: dict[str, SensorReader] = {}
        self._frames = {name: 0 for name in self.sensors}
        self._open_gaps: dict[str, dict[str, Any]] = {}

    def request_stop(self, reason: str = "stopped") -> None:
        """Ask the run to finish (safe from signal handlers and other threads)."""
        if self._stop_reason is None:
            self._stop_reason = reason
        self._stop.set()

    def run(self) -> CaptureResult:
        """Check the disk, open and start the sensors, record, and finish the session."""
        check_writable(self.out_dir, create=True, option="--out")
        opened: dict[str, Sensor] = {}
        try:
            for name, sensor in self.sensors.items():
                sensor.open()
                opened[name] = sensor
            infos = {name: s.info() for name, s in self.sensors.items()}
            check_space(self.out_dir, infos, self.duration_s)
            self.writer = SessionWriter(self.out_dir, sensors=infos, **self.session_args)
            self._start_readers()
            self._loop()
        finally:
            self._shutdown(opened)
        return self._finish()

    def _start_readers(self) -> None:
        start_ns = self.writer.record.clock.start_monotonic_ns
        try:
            for name, sensor in self.sensors.items():
                sensor.start()
                slots = max(2, math.ceil(sensor.info().fps * self.queue_s))
                reader = SensorReader(name, sensor, self._inbox, slots=slots, stop=self._stop, start_ns=start_ns)
                reader.mark_started()
                self._readers[name] = reader
        except BaseException:
            shutil.rmtree(self.writer.path, ignore_errors=True)  # nothing was recorded: leave no folder
            raise
        for reader in self._readers.values():
            reader.start()

    def elapsed_s(self) -> float:
        return (time.monotonic_ns() - self.writer.record.clock.start_monotonic_ns) / 1e9

    def _loop(self) -> None:
        live = set(self._readers)
        next_update = next_checkpoint = time.monotonic()
        last_frames, last_t = dict(self._frames), time.monotonic()
        while live and not self._stop.is_set():
            try:
                kind, name, payload = self._inbox.get(timeout=TICK_S)
            except queue.Empty:
                pass
            else:
                if kind == DONE:
                    live.discard(name)
                else:
                    self._handle(kind, name, payload)
            if self.duration_s is not None and self.elapsed_s() >= self.duration_s:
                self.request_stop("duration")
            now = time.monotonic()
            if now >= next_checkpoint:
                self._store_stats()
                self.writer.checkpoint()
                next_checkpoint = now + CHECKPOINT_S
            if self.on_update is not None and now >= next_update:
                self.on_update(self.status(last_frames, now - last_t))
                last_frames, last_t, next_update = dict(self._frames), now, now + UPDATE_S
        if not live:
            self.request_stop("sensors_ended")

    def _handle(self, kind: str, name: str, payload: Any) -> None:
        if kind == FRAME:
            self._readers[name].slots.release()
            if self.writer.failed is not None:
                return
            try:
                self.writer.add(name, payload)
                self._frames[name] += 1
            except ChunkWriteError as err:
                full = getattr(err.__cause__, "errno", None) == errno.ENOSPC
                self.writer.add_event(name, "disk_full" if full else "write_error", self.elapsed_s(), str(err))
                self.request_stop("disk_full" if full else "write_error")
        elif kind == EVENT:
            self.writer.add_event(name, payload.pop("kind"), payload.pop("t_s"), payload.pop("detail"), **payload)
            self.writer.checkpoint()
        elif kind == GAP:
            if payload["end_s"] is None:
                self._open_gaps[name] = payload
            else:
                self.writer.add_gap(name, Gap.from_json(payload))

    def status(self, last_frames: Mapping[str, int] | None = None, interval_s: float = 0.0) -> LiveStatus:
        """A snapshot for the live display; fps is measured since `last_frames`."""
        sensors = {}
        for name, reader in self._readers.items():
            stats = reader.stats()
            done = self._frames[name] - (last_frames or {}).get(name, 0)
            fps = done / interval_s if interval_s > 0 else 0.0
            sensors[name] = SensorStatus(
                self._frames[name], fps, stats.device_drops, reader.queue_drops, stats.crc_errors, reader.connected
            )
        return LiveStatus(self.elapsed_s(), self.duration_s, self.writer.bytes_written, sensors)

    def _store_stats(self) -> None:
        for name, reader in self._readers.items():
            stats = reader.stats()
            self.writer.update_stats(name, queue_drops=reader.queue_drops, **asdict(stats))

    def _shutdown(self, opened: Mapping[str, Sensor]) -> None:
        """Stop the sensors, let the readers return, then release the devices. A stop() or
        close() that fails does not keep the others running; it is recorded (`_release`)."""
        self._stop.set()
        for name, sensor in opened.items():
            self._release(name, sensor.stop, "stop_failed")
        for reader in self._readers.values():
            reader.join(JOIN_S)
        for name, sensor in opened.items():
            self._release(name, sensor.close, "close_failed")

    def _release(self, name: str, step: Callable[[], None], kind: str) -> None:
        """Run a sensor's stop or close; a failure becomes a session event of `kind` (stored
        when `_finish` closes the session). Before the session exists (a sensor failed to
        open, the space check refused) there is none to record it in: it is logged, beside
        the error that ended the run."""
        try:
            step()
        except Exception as err:
            detail = " ".join(f"{type(err).__name__}: {err}".split())  # one line
            writer = getattr(self, "writer", None)  # set once the session exists
            if writer is None:
                log.warning("%s: %s (%s)", name, kind, detail)
            else:
                writer.add_event(name, kind, self.elapsed_s(), detail)

    def _finish(self) -> CaptureResult:
        """Write what the readers queued before stopping, then close the session."""
        while True:
            try:
                kind, name, payload = self._inbox.get_nowait()
            except queue.Empty:
                break
            if kind != DONE:
                self._handle(kind, name, payload)
        end_s = self.elapsed_s()
        for name, gap in self._open_gaps.items():
            self.writer.add_gap(name, Gap.from_json({**gap, "end_s": end_s}))
        self._store_stats()
        reason = self._stop_reason or "stopped"
        self.writer.add_event("session", "stop", end_s, reason)
        path = self.writer.close()
        record = self.writer.record
        return CaptureResult(path, reason, end_s, record.stats, record.events, self.writer.bytes_written)


@contextmanager
def stop_on_signals(recorder: Recorder) -> Iterator[None]:
    """While inside, SIGINT and SIGTERM ask `recorder` to stop (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    wanted = (signal.SIGINT, signal.SIGTERM)
    previous = {sig: signal.getsignal(sig) for sig in wanted}

    def handler(signum: int, _frame: Any) -> None:
        recorder.request_stop(signal.Signals(signum).name)

    for sig in wanted:
        signal.signal(sig, handler)
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
