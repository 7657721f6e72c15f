"""A simulated capture at simulated time: every frame rendered at its nominal time and
written as fast as the simulator renders (`saeda capture --simulate --fast`).

The frames are the ones a real-time capture of the same rig records (the simulator
renders frame i at t = i / fps either way); the stamps are their nominal times from the
session's start, so a minute of session takes the seconds its rendering takes. What
only a real-time capture shows is left out: arrival jitter, queue drops, the live
display.
"""

from __future__ import annotations

import heapq
from collections.abc import Iterator
from pathlib import Path

from saeda_collect.capture.disk import check_space
from saeda_collect.capture.recorder import CaptureResult
from saeda_collect.capture.run import check_request
from saeda_collect.config import RigConfig
from saeda_collect.devices.base import Frame
from saeda_collect.devices.registry import make_sensor
from saeda_collect.errors import ConfigError
from saeda_collect.outputs import check_writable
from saeda_collect.session.writer import SessionWriter
from saeda_collect.simulation.sensor import SimulatedSensor

ARRIVAL_NS = 2_000_000  # every frame "arrives" this long after its nominal time, as a reader stamps it


def record_simulated(
    rig: RigConfig, out_dir: str | Path, *, task: str, label: str | None, duration_s: float, operator: str | None = None, note: str = ""
) -> CaptureResult:
    """Render `duration_s` seconds of every (simulated) sensor of `rig` into one new session under `out_dir`."""
    check_request(task, label, duration_s)
    sensors = {name: make_sensor(config) for name, config in rig.sensors.items()}
    if not all(isinstance(s, SimulatedSensor) for s in sensors.values()):
        raise ConfigError("a capture at simulated time needs simulated sensors (--simulate)")
    out_dir = Path(out_dir)
    check_writable(out_dir, create=True, option="--out")
    for sensor in sensors.values():
        sensor.open()
    infos = {name: s.info() for name, s in sensors.items()}
    check_space(out_dir, infos, duration_s)
    writer = SessionWriter(
        out_dir, rig=rig, sensors=infos, task=task, label=label, operator=operator, note=note, planned_duration_s=duration_s
    )
    start_ns = writer.backdate(duration_s + 1.0)  # every stamp lies before close() stamps the stop
    for name, frame in heapq.merge(*(_stream(name, s, start_ns, duration_s) for name, s in sensors.items()), key=lambda nf: nf[1].stamp_ns):
        writer.add(name, frame)
    writer.add_event("session", "stop", duration_s, "duration")
    path = writer.close(stop_ns=start_ns + round(duration_s * 1e9) + 2 * ARRIVAL_NS)
    return CaptureResult(path, "duration", duration_s, writer.record.stats, writer.record.events, writer.bytes_written)


def _stream(name: str, sensor: SimulatedSensor, start_ns: int, duration_s: float) -> Iterator[tuple[str, Frame]]:
    fps = sensor.config.fps
    for index in range(int(duration_s * fps)):
        t_s = index / fps
        yield name, Frame(data=sensor.frame_at(t_s), stamp_ns=start_ns + round(t_s * 1e9) + ARRIVAL_NS, counter=index)
