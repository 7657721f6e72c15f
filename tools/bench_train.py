"""What training's data path costs: decoding a split, and training read from memory or from the cache.

    python tools/bench_train.py DEMO/floor-ds@1.0.0 [--sensor radar] [--epochs 5] [--size 32x32]

`saeda train` and `saeda sweep` decode each split once through `saeda_model.data`'s
DataLoader over a `WindowDataset` (the version's `WindowTransform` makes every image).
Without `--cache` the decoded images stay in memory; with it they are streamed into a
.npy per sensor and memory-mapped, and training reads them a minibatch at a time
(`saeda_model.rows`). This times (a) the decode, in windows/s, and (b) training epochs
of the paper's encoder + a classifier head (Adam, batch 32, one torch thread) reading
scaled minibatches (`ScaledRows`, as every method does) from the in-memory images and
from the memory-mapped cache, side by side, and prints the ratios. Memory: the raw
frames the windows span, the decoded images, and the peak traced (tracemalloc) while
decoding into the cache and during a training epoch read from it.
"""

from __future__ import annotations

import argparse
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np
import torch

from saeda_collect.dataset import open_version
from saeda_model.data import WindowDataset
from saeda_model.nets import Encoder, NetConfig, make_head
from saeda_model.rows import ScaledRows
from saeda_model.scaling import Scaler
from saeda_model.transform import ViewSpec, WindowTransform, parse_size


def make_model(shape: tuple[int, int, int], n_classes: int) -> tuple[torch.nn.Module, torch.optim.Optimizer]:
    torch.manual_seed(0)
    model = torch.nn.Sequential(Encoder(NetConfig(shape)), make_head(100, n_classes))
    return model, torch.optim.Adam(model.parameters(), lr=1e-3)


def step(model: torch.nn.Module, opt: torch.optim.Optimizer, x: torch.Tensor, y: torch.Tensor) -> None:
    loss = torch.nn.functional.cross_entropy(model(x), y)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()


def epoch(model, opt, x: ScaledRows, y: np.ndarray, rng: np.random.Generator, batch: int = 32) -> int:
    order = rng.permutation(len(x))
    for start in range(0, len(x), batch):
        idx = order[start : start + batch]
        step(model, opt, x[idx], torch.from_numpy(y[idx]))
    return len(x)


def traced_peak(fn) -> int:
    tracemalloc.start()
    fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak


def raw_bytes(ds: WindowDataset, sensor: str) -> int:
    """Bytes of the distinct raw frames the split's windows span (windows overlap)."""
    total = 0
    for sid, rows in ds.table.groupby("session_id"):
        frames = ds.version.session(sid).frames(sensor)
        covered = set()
        for start, stop in zip(rows[f"{sensor}_start"], rows[f"{sensor}_stop"], strict=True):
            covered.update(range(int(start), int(stop)))
        total += len(covered) * int(np.prod(frames.shape[1:])) * frames.dtype.itemsize
    return total


def timed(fn, epochs: int) -> float:
    began, n = time.perf_counter(), 0
    for _ in range(epochs):
        n += fn()
    return n / (time.perf_counter() - began)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset", help="dataset version PATH@VER")
    ap.add_argument("--sensor", default="radar")
    ap.add_argument("--epochs", type=int, default=5)
    ap.add_argument("--size", default="32x32")
    ap.add_argument("--view", default="meanstd")
    args = ap.parse_args()
    torch.set_num_threads(1)  # as the methods train: one thread is fastest on a busy 2-core box

    version = open_version(args.dataset)
    transform = WindowTransform.for_version(version, [args.sensor], ViewSpec(args.view, parse_size(args.size)))
    ds = WindowDataset(version, transform, split="train")
    began = time.perf_counter()
    ds.decode()
    decode = len(ds) / (time.perf_counter() - began)
    labelled = np.flatnonzero(ds.labelled)
    labels = ds.labels(labelled)
    codes = {v: i for i, v in enumerate(sorted(set(labels.tolist())))}
    x, y = ds.arrays(args.sensor, labelled), np.array([codes[v] for v in labels], dtype=np.int64)
    scaler = Scaler.fit(x, "quantile")
    model, opt = make_model(x.shape[1:], len(codes))
    rng = np.random.default_rng(0)
    in_memory = timed(lambda: epoch(model, opt, ScaledRows(x, scaler), y, rng), args.epochs)
    with tempfile.TemporaryDirectory() as folder:
        cached = WindowDataset(version, transform, split="train", cache=Path(folder))
        decode_peak = traced_peak(cached.decode)
        mapped = ScaledRows(cached.arrays(args.sensor, labelled), scaler)
        from_cache = timed(lambda: epoch(model, opt, mapped, y, rng), args.epochs)
        epoch_peak = traced_peak(lambda: epoch(model, opt, mapped, y, rng))
    print(f"{len(ds)} train windows of {args.sensor} {tuple(x.shape[1:])}, {args.epochs} epochs, batch 32, 1 torch thread")
    print(f"decode through the DataLoader (once per run):   {decode:9.1f} windows/s")
    print(f"training epochs, images in memory:              {in_memory:9.1f} windows/s")
    print(f"training epochs, images memory-mapped (--cache): {from_cache:9.1f} windows/s ({from_cache / in_memory:.2f}x in memory)")
    print(f"one decode costs {in_memory / decode:.1f} training epochs")
    raw = raw_bytes(ds, args.sensor)
    decoded = ds.arrays(args.sensor).nbytes
    print(
        f"memory: raw frames of these windows {raw / 1e6:.1f} MB, decoded images {decoded / 1e6:.2f} MB ({raw / decoded:.0f}x smaller); "
        f"peak traced while decoding into the cache {decode_peak / 1e6:.2f} MB, during an epoch read from it {epoch_peak / 1e6:.2f} MB"
    )


if __name__ == "__main__":
    main()
