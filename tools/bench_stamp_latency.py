"""Stamp latency and CPU cost of the HPS-3D driver against the pty emulator.

The emulator runs in its own process (so its CPU is not counted) and writes
`time.monotonic_ns()` at send into each frame's first 4 depth pixels; the latency
is the driver's header stamp minus that send time (CLOCK_MONOTONIC is system-wide).
CPU is this process's getrusage over the streaming period, minus an idle baseline.

    python tools/bench_stamp_latency.py --frames 300 --fps 17
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import resource
import time
from multiprocessing.connection import Connection

import numpy as np
from rich.progress import Progress

from saeda_collect.config import SensorConfig
from saeda_collect.devices.hps3d.driver import HPS3DSensor
from saeda_collect.devices.hps3d.emulator import HPS3DEmulator, embedded_send_ns

TARGET_P99_MS = 2.0


def serve_emulator(fps: float, conn: Connection) -> None:
    """Child process: run the emulator until the parent says stop."""
    with HPS3DEmulator(fps=fps, embed_send_time=True) as emu:
        conn.send(emu.path)
        conn.recv()
        conn.send(emu.frames_dropped)


def cpu_seconds() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def idle_cpu_rate(seconds: float = 1.0) -> float:
    """CPU seconds per second of this process doing nothing (the baseline)."""
    c0, t0 = cpu_seconds(), time.monotonic()
    time.sleep(seconds)
    return (cpu_seconds() - c0) / (time.monotonic() - t0)


def measure(port: str, fps: float, n: int, warmup: int) -> tuple[np.ndarray, float, float]:
    """(latencies in ms, CPU seconds, wall seconds) over n frames after warmup."""
    sensor = HPS3DSensor(SensorConfig(name="lidar", driver="hps3d", fps=fps, options={"port": port}))
    latencies: list[int] = []
    # Redrawn by hand between frames: an auto-refresh thread would compete for the GIL
    # with the reader just when a header arrives and inflate the figure.
    with sensor, Progress(transient=True, auto_refresh=False) as progress:
        sensor.start()
        task = progress.add_task(f"{n} frames at {fps:g} fps", total=n)
        stream = sensor.frames()
        for _ in range(warmup):
            next(stream)  # the first frames wait for the reader to start
        c0, t0 = cpu_seconds(), time.monotonic()
        for frame in stream:
            latencies.append(frame.stamp_ns - embedded_send_ns(frame.data))
            progress.advance(task)
            if len(latencies) % 10 == 0:
                progress.refresh()
            if len(latencies) == n:
                break
        cpu, wall = cpu_seconds() - c0, time.monotonic() - t0
        stats = sensor.stats()
    if stats.device_drops or stats.crc_errors:
        print(f"warning: {stats.device_drops} device drops, {stats.crc_errors} CRC errors during the run")
    return np.asarray(latencies) / 1e6, cpu, wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300, help="frames to measure (default 300)")
    parser.add_argument("--fps", type=float, default=17.0, help="emulated frame rate (default 17)")
    parser.add_argument("--warmup", type=int, default=5, help="frames skipped first (default 5)")
    args = parser.parse_args()

    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=serve_emulator, args=(args.fps, child), daemon=True)
    proc.start()
    try:
        port = parent.recv()
        baseline = idle_cpu_rate()
        lat, cpu, wall = measure(port, args.fps, args.frames, args.warmup)
        parent.send("stop")
        emulator_drops = parent.recv()
    finally:
        proc.join(timeout=5)
    p50, p99, worst = np.percentile(lat, 50), np.percentile(lat, 99), lat.max()
    rate = cpu / wall
    print(f"frames: {lat.size} at {args.fps:g} fps over {wall:.1f} s (emulator-side drops: {emulator_drops})")
    print(f"stamp latency (host header stamp - send time): p50 {p50:.3f} ms, p99 {p99:.3f} ms, max {worst:.3f} ms")
    print(f"target p99 <= {TARGET_P99_MS} ms: p99/target = {p99 / TARGET_P99_MS:.2f} ({'met' if p99 <= TARGET_P99_MS else 'NOT met'})")
    print(f"driver CPU: {rate:.4f} s per recorded s ({rate - baseline:.4f} above an idle baseline of {baseline:.4f})")


if __name__ == "__main__":
    main()
