"""Benchmark the session writer against MCAP and plain zarr-python on the same frames.

    python tools/bench_writer.py [--seconds 120]

The simulated rig's frames (lidar 60x160 uint16 at 17 fps, radar 61x96 uint8 at 8 fps)
are rendered once into memory, then written three ways side by side, each flushing
every second of data, the unit a crash may lose:

1. saeda's `SessionWriter` (what capture uses: zarr v3 chunks of 1 s, radar frames in
   zstd, lidar frames transposed and bit-shuffled into blosc-zstd, crc32c per chunk,
   stamps and counters, crash-safe repair);
2. MCAP's Python writer (`mcap` from PyPI, the `bench` extra), zstd chunks, one message
   per frame with its stamp, `flush()` every second;
3. plain zarr-python: the same three arrays and chunks, zstd level 3, appended a second
   at a time.

Each writer first writes a few seconds untimed (imports, zarr's event loop and the codecs
warm up there, not in whichever writer happens to run first); then the writers take turns,
`--repeat` rounds, and each one's fastest round is reported: on a shared machine the
fastest is the one least disturbed by other work. It prints seconds of data written per
second of wall time (x real time), the same per second of the process's CPU time (all its
threads: less disturbed by other work than wall time), and the bytes of every file each
writer left (its metadata and index included) against the raw frame bytes. Nothing is
asserted.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import zarr
from mcap.writer import CompressionType, Writer
from rich.console import Console
from rich.table import Table
from zarr.codecs import ZstdCodec

from saeda_collect.config import simulated_rig
from saeda_collect.devices.base import Frame, SensorInfo
from saeda_collect.session.writer import SessionWriter
from saeda_collect.simulation import render_frames

SENSORS = {
    "lidar": SensorInfo("sim", "0", "0", (60, 160), "uint16", 17.0, "header", "lidar", "mm", 65300),
    "radar": SensorInfo("sim", "0", "0", (61, 96), "uint8", 8.0, "after_trigger", "radar", "power", None),
}


def frames(seconds: float) -> dict[str, np.ndarray]:
    return {s: render_frames(s, "wet_tiles", "floor", np.arange(int(seconds * i.fps)) / i.fps, i.shape, 0) for s, i in SENSORS.items()}


def by_second(data: dict[str, np.ndarray], seconds: float):
    """(sensor, frame index, stamp ns) in arrival order, a second at a time."""
    for second in range(int(seconds)):
        yield [
            (s, k, int(k / SENSORS[s].fps * 1e9))
            for s in SENSORS
            for k in range(int(second * SENSORS[s].fps), int((second + 1) * SENSORS[s].fps))
        ]


def saeda_writer(data: dict[str, np.ndarray], seconds: float, out: Path) -> Path:
    writer = SessionWriter(out, rig=simulated_rig(), sensors=SENSORS, task="floor", label="wet_tiles")
    t0 = writer.backdate(seconds + 1)
    for batch in by_second(data, seconds):
        for sensor, k, stamp in batch:
            writer.add(sensor, Frame(data[sensor][k], t0 + stamp, k))
    return writer.close()


def mcap_writer(data: dict[str, np.ndarray], seconds: float, out: Path) -> Path:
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


def zarr_writer(data: dict[str, np.ndarray], seconds: float, out: Path) -> Path:
    root = zarr.open_group(out / "plain.zarr", mode="w")
    arrays = {}
    for s, info in SENSORS.items():
        fps = int(info.fps)
        arrays[s] = (
            root.create_array(
                f"{s}/frames", shape=(0, *info.shape), chunks=(fps, *info.shape), dtype=info.dtype, compressors=ZstdCodec(level=3)
            ),
            root.create_array(f"{s}/stamps_ns", shape=(0,), chunks=(fps,), dtype="int64"),
            root.create_array(f"{s}/counter", shape=(0,), chunks=(fps,), dtype="int64"),
        )
    for batch in by_second(data, seconds):
        for s, (frames_a, stamps_a, counter_a) in arrays.items():
            rows = [(k, stamp) for sensor, k, stamp in batch if sensor == s]
            start = frames_a.shape[0]
            for array in arrays[s]:
                array.resize((start + len(rows), *array.shape[1:]))
            frames_a[start:] = data[s][[k for k, _ in rows]]
            stamps_a[start:] = [stamp for _, stamp in rows]
            counter_a[start:] = [k for k, _ in rows]
    return out / "plain.zarr"


WRITERS = {"saeda SessionWriter": saeda_writer, "MCAP (zstd)": mcap_writer, "zarr-python (zstd 3)": zarr_writer}
WARM_UP_S = 3.0


def size(path: Path) -> int:
    return path.stat().st_size if path.is_file() else sum(f.stat().st_size for f in path.rglob("*") if f.is_file())


def timed(write, data: dict[str, np.ndarray], seconds: float, out: Path) -> tuple[float, float, int]:
    """(wall seconds, CPU seconds, bytes on disk) of one writer writing `seconds` of `data`
    into the new folder `out`."""
    out.mkdir()
    began, cpu = time.perf_counter(), time.process_time()
    path = write(data, seconds, out)
    return time.perf_counter() - began, time.process_time() - cpu, size(path)


def fastest_rounds(data: dict[str, np.ndarray], seconds: float, repeat: int) -> dict[str, tuple[float, float, int]]:
    """Per writer: its fastest wall and CPU seconds over `repeat` rounds, taken in turns
    after a warm-up, and the bytes it wrote."""
    best: dict[str, tuple[float, float, int]] = {}
    with tempfile.TemporaryDirectory(prefix="saeda-bench-writer-") as work:
        for i, write in enumerate(WRITERS.values()):
            timed(write, data, min(WARM_UP_S, seconds), Path(work) / f"warm-up-{i}")
        for round_ in range(repeat):
            for i, (name, write) in enumerate(WRITERS.items()):
                wall, cpu, nbytes = timed(write, data, seconds, Path(work) / f"{round_}-{i}")
                before = best.get(name, (wall, cpu, nbytes))
                best[name] = (min(before[0], wall), min(before[1], cpu), nbytes)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=120.0, help="seconds of simulated frames")
    parser.add_argument("--repeat", type=int, default=5, help="rounds; each writer's fastest is reported")
    args = parser.parse_args()
    data = frames(args.seconds)
    raw = sum(a.nbytes for a in data.values())
    title = f"{args.seconds:g} s of simulated lidar + radar, flushed every second; fastest of {args.repeat} rounds"
    table = Table("writer", "x real time", "x real time per CPU s", "size / raw frames", "bytes", title=title)
    for name, (wall, cpu, nbytes) in fastest_rounds(data, args.seconds, args.repeat).items():
        table.add_row(name, f"{args.seconds / wall:.0f}x", f"{args.seconds / cpu:.0f}x", f"{nbytes / raw:.3f}x", f"{nbytes:,}")
    Console(width=120).print(table)


if __name__ == "__main__":
    main()
