"""Benchmark `saeda session import` against reading the same recording with the library
alone, and `saeda session export` against MCAP's own writer on the same frames.

    python tools/bench_import.py [--seconds 60] [--repeat 3]

The simulated rig's frames (tools/bench_writer.py's: lidar 60x160 at 17 fps, radar 61x96
at 8 fps, wet tiles) are written as ROS 2 bags by rosbags' writer (tests/helpers/ros_recordings.py:
the lidar an organised PointCloud2 of x, y, z, intensity float32 with z the depth in
metres, the radar a custom message with a float32 array), once with MCAP storage and once
with sqlite3. Then, side by side, best of `--repeat` rounds taken in turns:

1. import: `import_recording` of each bag into a new session, against reading every
   message of both topics and deserialising it with the library alone, writing nothing:
   rosbags' AnyReader for either bag, and for the MCAP bag also mcap's own indexed reader
   with rosbags' CDR deserialiser (the faster of the two is the baseline);
2. export: `export_session` of the session tools/bench_writer.py's saeda writer makes from
   the frames, against that benchmark's MCAP writer (zstd, the frames already in memory,
   raw bytes a message); both in x real time (seconds of data written per second).

Nothing is asserted; ratios above 1 mean saeda is faster.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from rich.console import Console
from rich.table import Table
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_types_from_msg

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "helpers"))
from bench_writer import frames, mcap_writer, saeda_writer  # the same frames and writers as the writer benchmark
from ros_recordings import MAP_TOML, storage_file, typestore, write_ros2_bag

from saeda_collect.interop.exporter import export_session
from saeda_collect.interop.importer import import_recording
from saeda_collect.interop.importmap import load_map


def rosbags_alone(bag: Path) -> int:
    """Every message of the bag read and deserialised by rosbags; returns how many."""
    with AnyReader([bag]) as reader:
        return sum(1 for connection, _, raw in reader.messages() if reader.deserialize(raw, connection.msgtype) is not None)


def mcap_alone(bag: Path) -> int:
    """Every message of the MCAP file read by mcap's indexed reader and deserialised by rosbags."""
    store, n = typestore(), 0
    with open(storage_file(bag), "rb") as stream:
        reader = make_reader(stream)
        for schema, _, message in reader.iter_messages():
            if schema.name not in store.fielddefs:
                store.register(get_types_from_msg(schema.data.decode(), schema.name))
            n += store.deserialize_cdr(message.data, schema.name) is not None
    return n


def timed(run) -> float:
    began = time.perf_counter()
    run()
    return time.perf_counter() - began


def best_of(runs: dict[str, object], repeat: int) -> dict[str, float]:
    """Each run's fastest wall time over `repeat` rounds, the runs taking turns (after one untimed warm-up each)."""
    for run in runs.values():
        run()
    best: dict[str, float] = {}
    for _ in range(repeat):
        for name, run in runs.items():
            best[name] = min(best.get(name, float("inf")), timed(run))
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="seconds of simulated frames")
    parser.add_argument("--repeat", type=int, default=3, help="rounds; each run's fastest is reported")
    args = parser.parse_args()
    data = frames(args.seconds)
    with tempfile.TemporaryDirectory(prefix="saeda-bench-import-") as work:
        work = Path(work)
        radar = data["radar"].astype(np.float32)
        bags = {storage: write_ros2_bag(work / storage, storage, data["lidar"], radar) for storage in ("mcap", "sqlite3")}
        (work / "map.toml").write_text(MAP_TOML.format(clock="header", radar_shape="61, 96"))
        import_map = load_map(work / "map.toml")
        runs = {
            "rosbags alone, MCAP bag": lambda: rosbags_alone(bags["mcap"]),
            "mcap alone, MCAP bag": lambda: mcap_alone(bags["mcap"]),
            "saeda import, MCAP bag": lambda: import_recording(bags["mcap"], import_map, fresh(work / "in")),
            "rosbags alone, sqlite3 bag": lambda: rosbags_alone(bags["sqlite3"]),
            "saeda import, sqlite3 bag": lambda: import_recording(bags["sqlite3"], import_map, fresh(work / "in")),
            "MCAP's writer (zstd), frames in memory": lambda: mcap_writer(data, args.seconds, fresh(work / "mcap")),
        }
        session = saeda_writer(data, args.seconds, fresh(work / "session"))
        runs |= {
            "saeda export (zstd), from the session": lambda: export_session(session, fresh(work / "out") / "x.mcap"),
            "saeda export (lz4), from the session": lambda: export_session(session, fresh(work / "out") / "x.mcap", compression="lz4"),
        }
        best = best_of(runs, args.repeat)
    show(best, args.seconds, args.repeat)


_FOLDERS = iter(range(1 << 30))


def fresh(parent: Path) -> Path:
    """A new empty folder under `parent`."""
    path = parent / str(next(_FOLDERS))
    path.mkdir(parents=True)
    return path


def show(best: dict[str, float], seconds: float, repeat: int) -> None:
    table = Table("run", "wall s", "x real time", "ratio", title=f"{seconds:g} s of simulated lidar + radar; fastest of {repeat} rounds")
    mcap_base = min(best["rosbags alone, MCAP bag"], best["mcap alone, MCAP bag"])
    baseline = {
        "saeda import, MCAP bag": mcap_base,
        "saeda import, sqlite3 bag": best["rosbags alone, sqlite3 bag"],
        "saeda export (zstd), from the session": best["MCAP's writer (zstd), frames in memory"],
        "saeda export (lz4), from the session": best["MCAP's writer (zstd), frames in memory"],
    }
    for name, wall in best.items():
        ratio = f"{baseline[name] / wall:.2f}x" if name in baseline else ""
        table.add_row(name, f"{wall:.3f}", f"{seconds / wall:.0f}x", ratio)
    Console(width=120).print(table)


if __name__ == "__main__":
    main()
