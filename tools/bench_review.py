"""Benchmark `saeda review`: write the .rrd of a simulated session and compare with its duration.

    python tools/bench_review.py [--seconds 300] [--out review.rrd]

Builds a session of the rig's shapes (lidar (60, 160) uint16 at 17 fps, radar
(61, 96) uint8 at 8 fps) with frames from saeda_collect.simulation when it is
installed (synthetic frames otherwise), a lidar unplug of 1.5 s and slight stamp
jitter, then times opening it and writing the review recording. Target: at most
5% of the session's duration (15 s for 5 minutes). Exits 1 when over.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.progress import track

from saeda_collect.config import simulated_rig
from saeda_collect.devices.base import Frame, SensorInfo
from saeda_collect.records.session import Gap
from saeda_collect.review import open_review, write_review
from saeda_collect.session.writer import SessionWriter

BUDGET = 0.05  # review write time / session duration
SENSORS = {
    "lidar": SensorInfo("sim", "0", "0", (60, 160), "uint16", 17.0, "header"),
    "radar": SensorInfo("sim", "0", "0", (61, 96), "uint8", 8.0, "after_trigger"),
}
GAP_S = (100.0, 101.5)  # lidar unplugged here (when the session is long enough)


def frames_for(sensor: str, t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    info = SENSORS[sensor]
    try:
        from saeda_collect.simulation.render import render_frames
    except ImportError:  # the simulator is optional here: synthetic frames of the same shape and dtype
        high = 3000 if sensor == "lidar" else 255
        return rng.integers(0, high, (t.size, *info.shape)).astype(info.dtype)
    return render_frames(sensor, "tiles", "floor", t, info.shape, seed=0)


def build_session(out: Path, seconds: float) -> Path:
    writer = SessionWriter(out, rig=simulated_rig(), sensors=SENSORS, task="floor", label="tiles")
    t0 = writer.backdate(seconds + 1)  # written faster than real time
    rng = np.random.default_rng(0)
    for sensor, info in SENSORS.items():
        t = np.arange(int(seconds * info.fps)) / info.fps + rng.uniform(0, 2e-3, int(seconds * info.fps))
        keep = ~((sensor == "lidar") & (t >= GAP_S[0]) & (t < GAP_S[1]))
        frames = frames_for(sensor, t, rng)
        for i in track(np.flatnonzero(keep), description=f"simulating {sensor}", transient=True):
            writer.add(sensor, Frame(frames[i], t0 + int(t[i] * 1e9), int(i)))
    if seconds > GAP_S[1]:
        writer.add_gap("lidar", Gap(start_s=GAP_S[0], end_s=GAP_S[1], reason="unplugged"))
        writer.add_event("lidar", "unplug", GAP_S[0], "bench")
        writer.add_event("lidar", "reconnect", GAP_S[1], "bench")
    return writer.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=300.0, help="simulated session length (default 300)")
    parser.add_argument("--out", type=Path, default=None, help="keep the .rrd here (default: a temporary folder)")
    args = parser.parse_args(argv)
    console = Console()
    with tempfile.TemporaryDirectory(prefix="saeda-bench-review-") as tmp:
        session = build_session(Path(tmp), args.seconds)
        out = args.out or Path(tmp) / "review.rrd"
        began = time.perf_counter()
        item = open_review(session)
        write_review(item, out)
        took = time.perf_counter() - began
        size_mb = out.stat().st_size / 1e6
        frames = ", ".join(f"{item.session.n_frames(s)} {s}" for s in item.session.sensors)
    ratio = took / args.seconds
    console.print(f"session {args.seconds:g} s ({frames} frames, {len(item.windows)} windows) -> .rrd {size_mb:.0f} MB")
    verdict = "[green]ok[/]" if ratio <= BUDGET else "[red]over budget[/]"
    console.print(f"review written in {took:.2f} s = {ratio:.2%} of the session's duration (budget {BUDGET:.0%}): {verdict}")
    return 0 if ratio <= BUDGET else 1


if __name__ == "__main__":
    sys.exit(main())
