"""Benchmark the capture path: simulated sensors through the real recorder and writer.

    python tools/bench_capture.py [--seconds 10] [--realtime-seconds 10] [--speed 200]

1. Throughput: unthrottled simulated sensors (realtime=False) for N seconds of
   wall time. Prints sustained frames/s per sensor, the ratio to the rig's
   nominal rate, and queue/device drops. Side by side, the same recorder fed
   by replay sensors (the simulator's frames rendered once, then repeated
   unthrottled) shows what the recorder and writer sustain when rendering
   costs nothing. Unthrottled producers always outrun a consumer in the same
   process, so these rows drop frames by design; the "paced" rows are the
   target: the simulator's frames delivered at `--speed` times the nominal
   rate (>= 200x) with zero drops, the queue holding the recorder's usual
   QUEUE_S seconds of frames at that rate.
2. Real time: the same sensors at their nominal rate, twice side by side in one
   run: the sensors alone (frames iterated, nothing stored) and through the
   recorder. The difference in process CPU seconds per recorded second is the
   recorder's cost (target <= 0.03, 3% of one core).

Nothing here is asserted; it prints what it measured.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import threading
import time
from collections.abc import Mapping

from rich.console import Console
from rich.table import Table

from saeda_collect.capture.recorder import QUEUE_S, CaptureResult, Recorder
from saeda_collect.capture.run import simulated_capture_rig
from saeda_collect.config import RigConfig
from saeda_collect.devices.base import Sensor
from saeda_collect.devices.registry import make_sensor
from saeda_collect.simulation.replay import PacedSensor, ReplaySensor

TASK, LABEL = "floor", "wet_tiles"


def build(realtime: bool, seed: int) -> tuple[RigConfig, dict[str, Sensor]]:
    rig = simulated_capture_rig(TASK, LABEL, seed=seed, realtime=realtime)
    return rig, {name: make_sensor(config) for name, config in rig.sensors.items()}


def record_for(seconds: float, realtime: bool, seed: int, replay: bool = False, speed: float | None = None) -> tuple[CaptureResult, float]:
    """One recording of `seconds`; returns its result and the process CPU seconds it took."""
    rig, sensors = build(realtime, seed)
    if replay:
        sensors = {name: ReplaySensor.rendered_by(s) for name, s in sensors.items()}
    queue_s = QUEUE_S
    if speed is not None:
        sensors = {name: PacedSensor(s, speed) for name, s in sensors.items()}
        queue_s = QUEUE_S * speed  # QUEUE_S seconds of frames at the paced rate
    with tempfile.TemporaryDirectory(prefix="saeda-bench-") as out:
        cpu0 = time.process_time()
        result = Recorder(sensors, out, rig=rig, task=TASK, label=LABEL, duration_s=seconds, queue_s=queue_s).run()
        return result, time.process_time() - cpu0


def sensors_alone(seconds: float, seed: int) -> float:
    """Process CPU seconds the real-time sensors take when their frames are only iterated."""
    _, sensors = build(True, seed)
    for sensor in sensors.values():
        sensor.open()
        sensor.start()

    def drain(sensor: Sensor) -> None:
        for _ in sensor.frames():
            pass

    threads = [threading.Thread(target=drain, args=(s,), daemon=True) for s in sensors.values()]
    cpu0 = time.process_time()
    for t in threads:
        t.start()
    time.sleep(seconds)
    for sensor in sensors.values():
        sensor.stop()
    for t in threads:
        t.join(5)
    cpu = time.process_time() - cpu0
    for sensor in sensors.values():
        sensor.close()
    return cpu


def throughput_table(runs: Mapping[str, CaptureResult], nominal: Mapping[str, float]) -> Table:
    table = Table(title="unthrottled sensors through the recorder and writer")
    for column in ("sensors", "sensor", "frames", "frames/s", "x real time", "queue drops", "device drops", "MB/s raw"):
        table.add_column(column, justify="right")
    for run, result in runs.items():
        for name, s in result.stats.items():
            rate = s.frames / result.elapsed_s
            mb_s = f"{result.bytes_written / 1e6 / result.elapsed_s:.1f}"
            table.add_row(
                run, name, str(s.frames), f"{rate:.0f}", f"{rate / nominal[name]:.0f}x", str(s.queue_drops), str(s.device_drops), mb_s
            )
    return table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="wall seconds of unthrottled capture")
    parser.add_argument("--realtime-seconds", type=float, default=10.0, help="seconds of real-time capture")
    parser.add_argument("--speed", type=float, default=200.0, help="paced rows: times the nominal frame rate")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    console = Console(width=120)
    console.print(f"{os.cpu_count()} CPU cores, load average {os.getloadavg()[0]:.1f}; sensors: simulated {TASK}/{LABEL}")

    nominal = {n: s.fps for n, s in simulated_capture_rig(TASK, LABEL).sensors.items()}
    runs = {
        "simulated": record_for(args.seconds, realtime=False, seed=args.seed)[0],
        "replay": record_for(args.seconds, realtime=False, seed=args.seed, replay=True)[0],
        f"paced {args.speed:g}x": record_for(args.seconds, realtime=False, seed=args.seed, speed=args.speed)[0],
    }
    console.print(throughput_table(runs, nominal))

    alone = sensors_alone(args.realtime_seconds, args.seed)
    live, cpu = record_for(args.realtime_seconds, realtime=True, seed=args.seed)
    per_s = (cpu - alone) / live.elapsed_s
    table = Table(title=f"real time: {args.realtime_seconds:g} s each, side by side")
    for column in ("run", "CPU s", "CPU s per recorded s"):
        table.add_column(column, justify="right")
    table.add_row("sensors alone", f"{alone:.3f}", f"{alone / args.realtime_seconds:.4f}")
    table.add_row("sensors + recorder + writer", f"{cpu:.3f}", f"{cpu / live.elapsed_s:.4f}")
    table.add_row("recorder + writer (difference)", f"{cpu - alone:.3f}", f"{per_s:.4f} ({per_s:.1%} of one core)")
    console.print(table)
    drops = {n: s.queue_drops + s.device_drops for n, s in live.stats.items()}
    frames = ", ".join(f"{n} {s.frames}" for n, s in live.stats.items())
    console.print(f"real-time frames: {frames}; drops {drops}")


if __name__ == "__main__":
    main()
