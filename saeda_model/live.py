"""The radar-only robot: a trained run's target encoder and head on a live stream.

    for p in run_live("runs/saeda-5", simulate_label="wet_tiles", duration_s=20):
        print(p.start_s, p.prediction)

Frames of the run's target sensor are kept in a rolling buffer; each time a window
(cut by the curation's windowing code with the run's window parameters) is complete,
the run's `WindowTransform` (saved in model.pt) makes its image, exactly as in
training, and the model predicts it. Optionally frames and predictions go to a Rerun .rrd file.
"""

from __future__ import annotations

import queue
import threading
import time
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from saeda_collect.capture.reader import DONE, FRAME, SensorReader
from saeda_collect.config import SensorConfig, load_rig
from saeda_collect.devices.base import Frame
from saeda_collect.devices.registry import make_sensor
from saeda_collect.errors import ConfigError, DeviceTimeoutError
from saeda_collect.windows import WindowParams, frame_span, window_starts
from saeda_model.evaluate import load_model
from saeda_model.run_config import RunSpec
from saeda_model.transform import WindowTransform

GRACE_S = 5.0  # wall time beyond --duration for a late first frame; a stalled device must not hang the robot
QUEUE_SLOTS = 64  # frames the reader may hold ahead of the model (more are dropped and counted, as in capture)


@dataclass(frozen=True)
class LivePrediction:
    start_s: float  # seconds from the first frame of the stream
    end_s: float
    prediction: Any
    n_frames: int


class WindowBuffer:
    """One sensor's frames as they arrive, cut into the windows curation would cut
    (`saeda_collect.windows`: window_starts from the first frame, frame_span per window)."""

    def __init__(self, params: WindowParams, fps: float) -> None:
        self.params, self.expected = params, params.length_s * fps
        self.frames: deque[np.ndarray] = deque()
        self.seconds: deque[float] = deque()
        self.first: float | None = None
        self.emitted = 0  # windows handed out so far
        self.received = 0  # frames added so far

    def add(self, data: np.ndarray, t_s: float) -> list[tuple[float, np.ndarray, np.ndarray]]:
        """Add one frame; return (start_s, frames, seconds) of every window it completes."""
        self.first = t_s if self.first is None else self.first
        self.received += 1
        self.frames.append(data)
        self.seconds.append(t_s)
        ready = []
        starts = window_starts(self.first, t_s, self.params)
        for start in starts[self.emitted :]:
            t = np.fromiter(self.seconds, float)
            span = frame_span(t, float(start), float(start) + self.params.length_s, self.expected)
            if span.stop > span.start:
                ready.append((float(start), np.stack(list(self.frames)[span.start : span.stop]), t[span.start : span.stop]))
        self.emitted = max(self.emitted, len(starts))
        self._forget_before(self.first + self.emitted * self.params.stride_s)
        return ready

    def _forget_before(self, t_s: float) -> None:
        while self.seconds and self.seconds[0] < t_s:
            self.seconds.popleft()
            self.frames.popleft()


def live_sensor_config(spec: RunSpec, task: str, rig: Path | None, simulate_label: str | None) -> SensorConfig:
    """The target sensor's config from a rig file, or the simulated rig over a surface."""
    if rig is not None:
        sensors = load_rig(rig).sensors
        if spec.target not in sensors:
            raise ConfigError(f"{rig}: no sensor {spec.target!r}, which this run was trained on (has {', '.join(sensors)})")
        return sensors[spec.target]
    from saeda_collect.capture.run import simulated_capture_rig

    return simulated_capture_rig(task, str(simulate_label), realtime=True).sensors[spec.target]


def run_live(
    run_dir: str | Path,
    *,
    rig: Path | None = None,
    simulate_label: str | None = None,
    duration_s: float = 30.0,
    rrd: Path | None = None,
) -> Iterator[LivePrediction]:
    """Yield one prediction per complete window of the live target stream for `duration_s`."""
    if duration_s <= 0:
        raise ConfigError(f"--duration {duration_s}: must be > 0 seconds")
    model, config, transform = load_model(run_dir)
    spec = config.spec
    robot = transform.restricted([spec.target])
    sensor_config = live_sensor_config(spec, config.trained_on.task, rig, simulate_label)
    sensor = make_sensor(sensor_config)  # checks the rig's values (frame size included) before anything is opened
    log = _rerun_log(rrd, spec.target) if rrd is not None else None
    buffer = WindowBuffer(robot.window, robot.sensors[spec.target].fps)
    with sensor:
        sensor.start()
        predicted = False
        for p in _predict(_frames_for(sensor, spec.target, duration_s), spec.target, buffer, model, robot, duration_s, log):
            predicted = True
            yield p
    if log is not None:
        log.close()
    if not predicted:
        raise DeviceTimeoutError(
            f"sensors.{spec.target}: no window of {buffer.params.length_s:g} s completed in {duration_s:g} s "
            f"({buffer.received} frame(s) at nominal {sensor_config.fps:g} fps); check the sensor or give a longer --duration"
        )


def _frames_for(sensor: Any, name: str, duration_s: float) -> Iterator[Frame]:
    """The sensor's frames until `duration_s` (+ GRACE_S) of wall time have passed, whether or
    not a frame comes: read on the capture's reader thread, so the deadline is checked
    while waiting (a sensor at 0.001 fps held `predict --live --duration 8` for 100 s)."""
    inbox: queue.SimpleQueue = queue.SimpleQueue()
    stop = threading.Event()
    reader = SensorReader(name, sensor, inbox, slots=QUEUE_SLOTS, stop=stop, start_ns=time.monotonic_ns())
    reader.mark_started()
    reader.start()
    deadline = time.monotonic() + duration_s + GRACE_S
    try:
        while (left := deadline - time.monotonic()) > 0:
            try:
                kind, _, payload = inbox.get(timeout=left)
            except queue.Empty:
                return
            if kind == DONE:
                return
            if kind == FRAME:
                reader.slots.release()
                yield payload
    finally:
        stop.set()
        sensor.stop()  # wakes a driver waiting for its next frame
        reader.join(timeout=GRACE_S)


def _predict(
    frames: Iterator[Frame], name: str, buffer: WindowBuffer, model: Any, transform: WindowTransform, duration_s: float, log: Any
) -> Iterator[LivePrediction]:
    t0_ns = None
    for frame in frames:
        t0_ns = frame.stamp_ns if t0_ns is None else t0_ns
        t_s = (frame.stamp_ns - t0_ns) / 1e9
        if t_s > duration_s:
            return
        if log is not None:
            log.frame(frame.data, t_s)
        for start, window_frames, seconds in buffer.add(np.asarray(frame.data), t_s):
            image = transform.image(name, window_frames, seconds, start)
            p = LivePrediction(start, start + buffer.params.length_s, model.predict(image[None])[0], len(window_frames))
            if log is not None:
                log.prediction(p)
            yield p


class _rerun_log:
    """Frames as images and predictions as text on the 'stream_time' timeline of an .rrd file."""

    def __init__(self, path: Path, sensor: str) -> None:
        import rerun as rr

        self.rr, self.sensor = rr, sensor
        self.rec = rr.RecordingStream("saeda_live")
        self.rec.save(str(path))

    def frame(self, data: np.ndarray, t_s: float) -> None:
        self.rec.set_time("stream_time", duration=t_s)
        self.rec.log(f"{self.sensor}/frame", self.rr.Image(np.asarray(data, dtype=np.float32)))

    def prediction(self, p: LivePrediction) -> None:
        self.rec.set_time("stream_time", duration=p.end_s)
        self.rec.log("prediction", self.rr.TextLog(f"{p.start_s:.1f}-{p.end_s:.1f} s: {p.prediction}"))

    def close(self) -> None:
        self.rec.flush()
        self.rec.disconnect()
