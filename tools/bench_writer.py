"""Benchmark the session writer against MCAP's on the same frames, surface by surface.

    python tools/bench_writer.py [--seconds 60] [--surfaces all | floor:wet_tiles,sandpaper:120 ...]

For each surface of the simulator's table (every label of the floor and sandpaper tasks,
`--surfaces all`, the default), the simulated rig's frames (lidar 60x160 uint16 at 17 fps,
radar 61x96 uint8 at 8 fps) are rendered once into memory, then written two ways side by
side, each flushing every second of data, the unit a crash may lose:

1. saeda's `SessionWriter` (what capture uses: zarr v3 chunks of 1 s, radar frames in
   zstd, lidar frames transposed and bit-shuffled into blosc-zstd, crc32c per chunk,
   stamps and counters, crash-safe repair);
2. MCAP's Python writer (`mcap` from PyPI, the `bench` extra), zstd chunks, one message
   per frame with its stamp, `flush()` every second.

Each writer first writes a few seconds untimed (imports, zarr's event loop and the codecs
warm up there, not in whichever writer happens to run first); then the writers take turns,
`--repeat` rounds, and each one's fastest round is reported: on a shared machine the
fastest is the one least disturbed by other work. A row per surface gives each writer's
seconds of data written per second of wall time (x real time) and the bytes of every file
it left (its metadata and index included) against the raw frame bytes, then saeda's speed
over MCAP's (by wall time, and by the process's CPU time, all its threads: less disturbed
by other work), its size over MCAP's, and whether the row holds the target: at least
TARGET_SPEED_RATIO times MCAP's speed by wall time, no more than its bytes. Nothing is
asserted.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from mcap.writer import CompressionType, Writer
from rich.console import Console
from rich.table import Table

from saeda_collect.config import simulated_rig
from saeda_collect.devices.base import Frame, SensorInfo
from saeda_collect.session.writer import SessionWriter
from saeda_collect.simulation import render_frames
from saeda_collect.tasks import FLOOR, SANDPAPER

SENSORS = {
    "lidar": SensorInfo("sim", "0", "0", (60, 160), "uint16", 17.0, "header", "lidar", "mm", 65300),
    "radar": SensorInfo("sim", "0", "0", (61, 96), "uint8", 8.0, "after_trigger", "radar", "power", None),
}
# (task, label): the surface `frames` renders unless told another (tools/bench_import.py's).
WET_TILES = ("floor", "wet_tiles")
SURFACES = [(task.name, label) for task in (FLOOR, SANDPAPER) for label in task.labels]
TARGET_SPEED_RATIO = 1.2
WARM_UP_S = 3.0


def frames(seconds: float, surface: tuple[str, str] = WET_TILES) -> dict[str, np.ndarray]:
    task, label = surface
    return {s: render_frames(s, label, task, np.arange(int(seconds * i.fps)) / i.fps, i.shape, 0) for s, i in SENSORS.items()}


def by_second(data: dict[str, np.ndarray], seconds: float):
    """(sensor, frame index, stamp ns) in arrival order, a second at a time."""
    for second in range(int(seconds)):
        yield [
            (s, k, int(k / SENSORS[s].fps * 1e9))
            for s in SENSORS
            for k in range(int(second * SENSORS[s].fps), int((second + 1) * SENSORS[s].fps))
        ]


def saeda_writer(data: dict[str, np.ndarray], seconds: float, out: Path, surface: tuple[str, str] = WET_TILES) -> Path:
    task, label = surface
    writer = SessionWriter(out, rig=simulated_rig(), sensors=SENSORS, task=task, label=label)
    t0 = writer.backdate(seconds + 1)
    for batch in by_second(data, seconds):
        for sensor, k, stamp in batch:
            writer.add(sensor, Frame(data[sensor][k], t0 + stamp, k))
    return writer.close()


def mcap_writer(data: dict[str, np.ndarray], seconds: float, out: Path, surface: tuple[str, str] = WET_TILES) -> Path:
    path = out / "session.mcap"
    with open(path, "wb") as f:
        writer = Writer(f, compression=CompressionType.ZSTD)
        writer.start()
        schema = writer.register_schema(name="frame", encoding="raw", data=b"")
        channels = {s: writer.register_channel(topic=s, message_encoding="raw", schema_id=schema) for s in SENSORS}
        for batch in by_second(data, seconds):
            for sensor, k, stamp in batch:
                writer.add_message(channels[sensor], log_time=stamp, data=data[sensor][k].tobytes(), publish_time=stamp, sequence=k)
            writer.flush()  # a second of frames on disk, as the session writer's chunks
        writer.finish()
    return path


WriterFn = Callable[[dict[str, np.ndarray], float, Path, tuple[str, str]], Path]
WRITERS: dict[str, WriterFn] = {"saeda": saeda_writer, "MCAP": mcap_writer}


def size(path: Path) -> int:
    return path.stat().st_size if path.is_file() else sum(f.stat().st_size for f in path.rglob("*") if f.is_file())


def timed(write: WriterFn, data: dict[str, np.ndarray], seconds: float, out: Path, surface: tuple[str, str]) -> tuple[float, float, int]:
    """(wall seconds, CPU seconds, bytes on disk) of one writer writing `seconds` of `data`
    into the new folder `out`."""
    out.mkdir()
    began, cpu = time.perf_counter(), time.process_time()
    path = write(data, seconds, out, surface)
    return time.perf_counter() - began, time.process_time() - cpu, size(path)


def fastest_rounds(
    data: dict[str, np.ndarray], seconds: float, repeat: int, surface: tuple[str, str]
) -> dict[str, tuple[float, float, int]]:
    """Per writer: its fastest wall and CPU seconds over `repeat` rounds, taken in turns
    after a warm-up, and the bytes it wrote."""
    best: dict[str, tuple[float, float, int]] = {}
    with tempfile.TemporaryDirectory(prefix="saeda-bench-writer-") as work:
        for i, write in enumerate(WRITERS.values()):
            timed(write, data, min(WARM_UP_S, seconds), Path(work) / f"warm-up-{i}", surface)
        for round_ in range(repeat):
            for i, (name, write) in enumerate(WRITERS.items()):
                wall, cpu, nbytes = timed(write, data, seconds, Path(work) / f"{round_}-{i}", surface)
                before = best.get(name, (wall, cpu, nbytes))
                best[name] = (min(before[0], wall), min(before[1], cpu), nbytes)
    return best


def parse_surfaces(text: str) -> list[tuple[str, str]]:
    """`all`, or task:label pairs separated by commas (a label alone is a floor's)."""
    if text == "all":
        return SURFACES
    chosen = [tuple(item.split(":", 1)) if ":" in item else (FLOOR.name, item) for item in text.split(",")]
    unknown = [f"{t}:{label}" for t, label in chosen if (t, label) not in SURFACES]
    if unknown:
        raise SystemExit(
            f"--surfaces: {', '.join(unknown)} is not a simulated surface; choose from {', '.join(f'{t}:{label}' for t, label in SURFACES)}"
        )
    return chosen  # type: ignore[return-value]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="seconds of simulated frames per surface")
    parser.add_argument("--repeat", type=int, default=5, help="rounds; each writer's fastest is reported")
    parser.add_argument("--surfaces", default="all", help="all (default), or task:label pairs separated by commas")
    args = parser.parse_args()
    title = (
        f"{args.seconds:g} s of simulated lidar + radar per surface, flushed every second; fastest of {args.repeat} rounds; "
        f"holds: saeda >= {TARGET_SPEED_RATIO:g}x MCAP's speed and no larger"
    )
    table = Table(
        "surface",
        "saeda x real time",
        "MCAP x real time",
        "speed ratio",
        "per CPU s",
        "saeda size / raw",
        "MCAP size / raw",
        "size ratio",
        "holds",
        title=title,
    )
    for surface in parse_surfaces(args.surfaces):
        data = frames(args.seconds, surface)
        raw = sum(a.nbytes for a in data.values())
        best = fastest_rounds(data, args.seconds, args.repeat, surface)
        (saeda_s, saeda_cpu, saeda_b), (mcap_s, mcap_cpu, mcap_b) = best["saeda"], best["MCAP"]
        speed = mcap_s / saeda_s
        holds = speed >= TARGET_SPEED_RATIO and saeda_b <= mcap_b
        table.add_row(
            ":".join(surface),
            f"{args.seconds / saeda_s:.0f}x",
            f"{args.seconds / mcap_s:.0f}x",
            f"{speed:.2f}x",
            f"{mcap_cpu / saeda_cpu:.2f}x",
            f"{saeda_b / raw:.4f}",
            f"{mcap_b / raw:.4f}",
            f"{saeda_b / mcap_b:.4f}",
            "yes" if holds else "no",
        )
    Console(width=160).print(table)


if __name__ == "__main__":
    main()
