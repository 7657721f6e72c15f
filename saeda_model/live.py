"""The radar-only robot: a trained run's target encoder and head on a live stream.

    for p in run_live("runs/saeda-5", simulate_label="wet_tiles", duration_s=20):
        print(p.start_s, p.prediction)

Frames of the run's target sensor are kept in a rolling buffer; each time a window
(the run's dataset windowing: 5 s, 3 s stride by default) is complete it is decoded
exactly as in training (nominal-rate grid, masking, the run's normalisation, view)
and predicted. Optionally frames and predictions go to a Rerun .rrd file.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from saeda_collect.config import SensorConfig, load_rig
from saeda_collect.devices.registry import make_sensor
from saeda_collect.errors import ConfigError
from saeda_collect.windows import WindowParams
from saeda_model.data import Norm, ViewSpec, frames_to_image, grid_indices
from saeda_model.evaluate import load_model, run_norms
from saeda_model.run import RunSpec


@dataclass(frozen=True)
class LivePrediction:
    start_s: float  # seconds from the first frame of the stream
    end_s: float
    prediction: Any
    n_frames: int


class WindowBuffer:
    """Frames with their stream times; emits (start_s, frames, seconds) per complete window."""

    def __init__(self, params: WindowParams) -> None:
        self.params = params
        self.frames: deque[np.ndarray] = deque()
        self.seconds: deque[float] = deque()
        self.next_start = 0.0

    def add(self, data: np.ndarray, t_s: float) -> list[tuple[float, np.ndarray, np.ndarray]]:
        self.frames.append(data)
        self.seconds.append(t_s)
        ready = []
        while t_s >= self.next_start + self.params.length_s:
            start = self.next_start
            t = np.fromiter(self.seconds, float)
            inside = (t >= start) & (t < start + self.params.length_s)
            if inside.any():
                stack = np.stack([f for f, keep in zip(self.frames, inside) if keep])
                ready.append((start, stack, t[inside]))
            self.next_start += self.params.stride_s
            while self.seconds and self.seconds[0] < self.next_start:
                self.seconds.popleft()
                self.frames.popleft()
        return ready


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
    model, config = load_model(run_dir)
    spec = RunSpec.from_dict(config["spec"])
    params = WindowParams.from_dict(config["dataset"]["window_params"]) if config["dataset"].get("window_params") else WindowParams()
    norm = run_norms(config, [spec.target])[spec.target]
    sensor_config = live_sensor_config(spec, config["dataset"]["task"], rig, simulate_label)
    log = _rerun_log(rrd, spec.target) if rrd is not None else None
    buffer, fps = WindowBuffer(params), float(sensor_config.fps)
    sensor = make_sensor(sensor_config)
    with sensor:
        sensor.start()
        try:
            yield from _stream(sensor, buffer, model, norm, spec.view, fps, duration_s, log)
        finally:
            sensor.stop()
    if log is not None:
        log.close()


def _stream(sensor: Any, buffer: WindowBuffer, model: Any, norm: Norm, view: ViewSpec, fps: float, duration_s: float, log: Any) -> Iterator[LivePrediction]:
    t0_ns, deadline = None, time.monotonic() + duration_s + 5.0  # a stalled device must not hang the robot
    for frame in sensor.frames():
        t0_ns = frame.stamp_ns if t0_ns is None else t0_ns
        t_s = (frame.stamp_ns - t0_ns) / 1e9
        if t_s > duration_s or time.monotonic() > deadline:
            break
        if log is not None:
            log.frame(frame.data, t_s)
        for start, frames, seconds in buffer.add(np.asarray(frame.data), t_s):
            image = frames_to_image(frames[grid_indices(seconds, start, fps, view.length_s)], norm, view)
            p = LivePrediction(start, start + buffer.params.length_s, model.predict(image[None])[0], len(frames))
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
