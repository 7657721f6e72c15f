"""Benchmark datasets: build time, size, a label-only version, random window reads.

    python tools/bench_dataset.py [--minutes 5] [--reads 500] [--keep DIR] [--s3]

Writes 8 floor sessions of `--minutes` each (simulated frames: lidar (60, 160)
uint16 @ 17 fps, radar (61, 96) uint8 @ 8 fps), then side by side on the same disk:

1. build: `init` + `add` of all sessions (one commit), and `tag 1.0.0` (statistics),
   against a plain zarr-python copy of the same arrays (target <= 1.5x);
2. size: the repository against the raw session folders (target <= 1.1x);
3. a second version that changes one label (target: adds < 1% to the repository);
4. random window reads per second from the tagged version, from its frames cache
   (`open_version(..., frames_cache=DIR)`, decoded once into memory maps), next to
   slicing the same frames from in-memory numpy arrays.

With `--s3` the same dataset is also built on S3 (moto's server on 127.0.0.1, in this
process: a stand-in for the protocol, not for AWS's latency or bandwidth) and a second
table puts the S3 rows beside the folder's: build, size, reads/s and the S3 requests
one window read costs.

Nothing is asserted; it prints what it measured.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import zarr
from rich.console import Console
from rich.progress import track
from rich.table import Table

from saeda_collect.config import simulated_rig
from saeda_collect.dataset import add_sessions, init_dataset, open_version, tag_version
from saeda_collect.dataset.integrity import batches
from saeda_collect.dataset.labels import open_label_target
from saeda_collect.devices.base import Frame, SensorInfo
from saeda_collect.labels import LabelRequest, set_labels
from saeda_collect.session import layout
from saeda_collect.session.reader import Session
from saeda_collect.session.writer import SessionWriter
from saeda_collect.tasks import FLOOR

SENSORS = {
    "lidar": SensorInfo("sim", "0", "0", (60, 160), "uint16", 17.0, "header"),
    "radar": SensorInfo("sim", "0", "0", (61, 96), "uint8", 8.0, "after_trigger"),
}


def frames_of(sensor: str, label: str, t: np.ndarray, seed: int) -> np.ndarray:
    try:
        from saeda_collect.simulation import render_frames
    except ImportError:  # the simulator is optional here: synthetic frames of the same shapes
        info = SENSORS[sensor]
        rng = np.random.default_rng(seed)
        return rng.integers(0, 3000 if sensor == "lidar" else 255, (len(t), *info.shape)).astype(info.dtype)
    return render_frames(sensor, label, "floor", t, SENSORS[sensor].shape, seed)


def write_session(out: Path, label: str, minutes: float, seed: int) -> Path:
    writer = SessionWriter(out, rig=simulated_rig(), sensors=SENSORS, task="floor", label=label)
    t0 = writer.backdate(minutes * 60 + 1)  # written faster than real time
    rng = np.random.default_rng(seed)
    for sensor, info in SENSORS.items():
        n = int(minutes * 60 * info.fps)
        t = np.arange(n) / info.fps + rng.uniform(0, 2e-3, n)  # arrival jitter
        for i, frame in enumerate(frames_of(sensor, label, t, seed)):
            writer.add(sensor, Frame(frame, t0 + int(t[i] * 1e9), i))
    return writer.close()


def du(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())


def plain_copy(sessions: list[Path], out: Path) -> float:
    """Seconds to copy every session array into plain zarr (LocalStore), same chunks and batches."""
    start = time.perf_counter()
    for path in sessions:
        session = Session(path)
        root = zarr.open_group(out / path.name, mode="w")
        for sensor in session.sensors:
            for name in layout.ARRAYS:
                source = session.root[f"{sensor}/{name}"]
                target = root.create_array(f"{sensor}/{name}", shape=source.shape, chunks=source.chunks, dtype=source.dtype)
                for first, rows in batches(source):
                    target[first : first + len(rows)] = rows
    return time.perf_counter() - start


def timed(fn, *args, **kwargs) -> tuple[float, object]:
    start = time.perf_counter()
    result = fn(*args, **kwargs)
    return time.perf_counter() - start, result


def read_rates(target: str, n_reads: int, seed: int, cache: Path) -> tuple[float, float, float, float]:
    """Random window reads per second (each window copied out): from the dataset, from
    its frames cache (and the seconds the cache took to build), and from in-memory numpy arrays."""
    version = open_version(target)
    table = version.window_table()
    picks = np.random.default_rng(seed).integers(0, len(table), n_reads)
    rows = [(table.session_id.iat[i], int(table.window.iat[i])) for i in picks]
    dataset_rate = reads_per_s(version, rows)
    cached = open_version(target, frames_cache=cache)
    build_s, _ = timed(lambda: [cached.window_frames(sid, 0) for sid in cached.sessions()])  # decodes each session once
    cached_rate = reads_per_s(cached, rows)
    memory = {(sid, s): version.session(sid).frames(s)[:] for sid in version.sessions() for s in SENSORS}
    spans = {(sid, w.id): w.spans for sid in version.sessions() for w in version.windows(sid)}
    start = time.perf_counter()
    for sid, window in rows:
        {s: memory[sid, s][span.start : span.stop].copy() for s, span in spans[sid, window].items()}
    return dataset_rate, cached_rate, build_s, n_reads / (time.perf_counter() - start)


def reads_per_s(version, rows: list[tuple[str, int]]) -> float:
    start = time.perf_counter()
    for sid, window in rows:
        {s: np.array(frames) for s, frames in version.window_frames(sid, window).items()}
    return len(rows) / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=5.0, help="minutes per surface (8 surfaces)")
    parser.add_argument("--reads", type=int, default=500, help="random window reads")
    parser.add_argument("--keep", type=Path, default=None, help="work here and keep the files (default: a temp dir)")
    parser.add_argument("--s3", action="store_true", help="also build and read it on S3 (moto's server on 127.0.0.1)")
    args = parser.parse_args()
    work = args.keep or Path(tempfile.mkdtemp(prefix="saeda-bench-dataset-", dir=os.environ.get("TMPDIR")))
    work.mkdir(parents=True, exist_ok=True)
    sessions = [
        write_session(work / "sessions", label, args.minutes, seed)
        for seed, label in enumerate(track(FLOOR.labels, description="writing sessions"))
    ]
    raw = du(work / "sessions")
    copy_s = plain_copy(sessions, work / "plain")
    ds = str(work / "dataset")
    add_s, tag_s, size_1, size_2 = build(ds, sessions, lambda: du(Path(ds)))
    rates = read_rates(f"{ds}@1.1.0", args.reads, seed=0, cache=work / "frames-cache")
    report(args.minutes, raw, copy_s, add_s, tag_s, size_1, size_2, *rates)
    if args.s3:
        s3_rows(args, sessions, work, (add_s + tag_s, size_2, *rates))


def build(ds: str, sessions: list[Path], size) -> tuple[float, float, int, int]:
    """Seconds to init + add and to tag 1.0.0, and the size after 1.0.0 and after a
    one-label 1.1.0."""
    add_s, _ = timed(lambda: (init_dataset(ds, "floor"), add_sessions(ds, sessions)))
    tag_s, _ = timed(tag_version, ds, "1.0.0", "bench")
    size_1 = size()
    target = open_label_target(ds)
    sid = target.session_ids()[0]
    set_labels(target, [LabelRequest("wet_tiles" if "wet_tiles" not in sid else "tiles", session_id=sid, window=3)], "bench")
    tag_version(ds, "1.1.0", "one label changed")
    return add_s, tag_s, size_1, size()


class RequestCount(logging.Handler):
    """S3 GET requests served, counted from the test server's request log."""

    def __init__(self) -> None:
        super().__init__()
        self.gets = 0

    def emit(self, record: logging.LogRecord) -> None:
        self.gets += "GET /" in record.getMessage()  # the server colours its lines: match inside


def s3_rows(args, sessions: list[Path], work: Path, folder: tuple) -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "helpers"))
    from s3_server import s3_server  # moto, from the test extra

    with s3_server() as (_, server):
        os.environ.update(server.env())
        bucket = server.new_bucket()
        ds = f"s3://{bucket}/dataset"

        def objects() -> int:
            pages = server.client().get_paginator("list_objects_v2").paginate(Bucket=bucket)
            return sum(o["Size"] for page in pages for o in page.get("Contents", []))

        add_s, tag_s, _, size_2 = build(ds, sessions, objects)
        counter, log = RequestCount(), logging.getLogger("werkzeug")
        log.handlers, log.propagate = [counter], False  # counted, not printed
        log.setLevel(logging.INFO)
        version = open_version(f"{ds}@1.1.0")
        table = version.window_table()
        picks = np.random.default_rng(1).integers(0, len(table), args.reads)
        rows = [(table.session_id.iat[i], int(table.window.iat[i])) for i in picks]
        counter.gets = 0
        direct = reads_per_s(version, rows)
        gets_per_read = counter.gets / len(rows)
        log.setLevel(logging.ERROR)
        _, cached, cache_s, _ = read_rates(f"{ds}@1.1.0", args.reads, seed=0, cache=work / "frames-cache-s3")
    table = Table("figure", "S3 (moto, 127.0.0.1)", "folder", "ratio", title="the same dataset on S3 and in a folder")
    f_build, f_size, f_direct, f_cached, f_cache_s, _ = folder
    for name, a, b, fmt in [
        ("build: init + add + tag (s)", add_s + tag_s, f_build, "{:.2f}"),
        ("size with 1.1.0 (MB)", size_2 / 1e6, f_size / 1e6, "{:.1f}"),
        ("random window reads/s", direct, f_direct, "{:.0f}"),
        ("random window reads/s, frames cache", cached, f_cached, "{:.0f}"),
        ("frames cache build (s)", cache_s, f_cache_s, "{:.2f}"),
    ]:
        table.add_row(name, fmt.format(a), fmt.format(b), f"{a / b:.2f}x")
    table.add_row("S3 GET requests per window read (first read of each array included)", f"{gets_per_read:.2f}", "-", "")
    Console(width=160).print(table)


def report(minutes, raw, copy_s, add_s, tag_s, size_1, size_2, dataset_rate, cached_rate, build_s, memory_rate) -> None:
    table = Table("figure", "dataset", "reference", "ratio", "target", title=f"8 floor sessions x {minutes:g} min")
    table.add_row("build: init + add (s)", f"{add_s:.2f}", f"{copy_s:.2f} plain zarr copy", f"{add_s / copy_s:.2f}x", "<= 1.5x")
    table.add_row(
        "build + tag 1.0.0 with stats (s)", f"{add_s + tag_s:.2f}", f"{copy_s:.2f} plain zarr copy", f"{(add_s + tag_s) / copy_s:.2f}x", ""
    )
    table.add_row("size (MB)", f"{size_1 / 1e6:.1f}", f"{raw / 1e6:.1f} raw sessions", f"{size_1 / raw:.3f}x", "<= 1.1x")
    table.add_row(
        "version 1.1.0, one label (kB added)",
        f"{(size_2 - size_1) / 1e3:.1f}",
        f"{size_1 / 1e6:.1f} MB repository",
        f"{100 * (size_2 - size_1) / size_1:.4f}%",
        "< 1%",
    )
    table.add_row(
        "random window reads/s", f"{dataset_rate:.0f}", f"{memory_rate:.0f} in-memory numpy", f"{dataset_rate / memory_rate:.3f}x", ""
    )
    table.add_row(
        "random window reads/s, frames cache",
        f"{cached_rate:.0f}",
        f"{memory_rate:.0f} in-memory numpy",
        f"{cached_rate / memory_rate:.3f}x",
        ">= 0.5x",
    )
    table.add_row("frames cache build (s)", f"{build_s:.2f}", f"{add_s:.2f} dataset build", f"{build_s / add_s:.2f}x", "")
    Console(width=160).print(table)


if __name__ == "__main__":
    main()
