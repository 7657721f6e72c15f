"""What training's data path costs: decoding a split through the DataLoader vs training on it.

    python tools/bench_train.py DEMO/floor-ds@1.0.0 [--sensor radar] [--epochs 5] [--size 32x32]

`saeda train` and `saeda sweep` decode each split once through `saeda_model.data`'s
DataLoader over a `WindowDataset` (the version's `WindowTransform` makes every image)
and then train the methods on the decoded arrays. This times (a) that decode, in
windows/s, and (b) training epochs of the paper's encoder + a classifier head (Adam,
batch 32, one torch thread) on the decoded arrays, and prints their ratio: how many
training epochs one decode costs. Memory: training holds the decoded images, never the
raw frames; it prints both sizes and the peak memory traced (tracemalloc) while decoding.
"""

from __future__ import annotations

import argparse
import time
import tracemalloc

import numpy as np
import torch

from saeda_collect.dataset import open_version
from saeda_model.data import WindowDataset
from saeda_model.transform import ViewSpec, WindowTransform, parse_size
from saeda_model.nets import Encoder, NetConfig, make_head


def make_model(shape: tuple[int, int, int], n_classes: int) -> tuple[torch.nn.Module, torch.optim.Optimizer]:
    torch.manual_seed(0)
    model = torch.nn.Sequential(Encoder(NetConfig(shape)), make_head(100, n_classes))
    return model, torch.optim.Adam(model.parameters(), lr=1e-3)


def step(model: torch.nn.Module, opt: torch.optim.Optimizer, x: torch.Tensor, y: torch.Tensor) -> None:
    loss = torch.nn.functional.cross_entropy(model(x), y)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()


def epoch_from_memory(model, opt, x: np.ndarray, y: np.ndarray, rng: np.random.Generator, batch: int = 32) -> int:
    order = rng.permutation(len(x))
    for start in range(0, len(x), batch):
        idx = order[start : start + batch]
        step(model, opt, torch.from_numpy(x[idx]), torch.from_numpy(y[idx]))
    return len(x)


def raw_bytes(ds: WindowDataset, sensor: str) -> int:
    """Bytes of the distinct raw frames the split's windows span (windows overlap)."""
    total = 0
    for sid, rows in ds.table.groupby("session_id"):
        frames = ds.version.session(sid).frames(sensor)
        covered = set()
        for start, stop in zip(rows[f"{sensor}_start"], rows[f"{sensor}_stop"]):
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
    traced = WindowDataset(version, transform, split="train")
    tracemalloc.start()
    traced.decode()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    labelled = np.flatnonzero(ds.labelled)
    labels = ds.labels(labelled)
    codes = {v: i for i, v in enumerate(sorted(set(labels.tolist())))}
    x, y = ds.arrays(args.sensor, labelled), np.array([codes[v] for v in labels], dtype=np.int64)
    model, opt = make_model(x.shape[1:], len(codes))
    rng = np.random.default_rng(0)
    train = timed(lambda: epoch_from_memory(model, opt, x, y, rng), args.epochs)
    print(f"{len(ds)} train windows of {args.sensor} {tuple(x.shape[1:])}, {args.epochs} epochs, batch 32, 1 torch thread")
    print(f"decode through the DataLoader (once per run): {decode:9.1f} windows/s")
    print(f"training epochs on the decoded arrays:        {train:9.1f} windows/s")
    print(f"one decode costs {train / decode:.1f} training epochs")
    raw = raw_bytes(ds, args.sensor)
    decoded = ds.arrays(args.sensor).nbytes
    print(f"memory: raw frames of these windows {raw / 1e6:.1f} MB, decoded images {decoded / 1e6:.2f} MB ({raw / decoded:.0f}x smaller), "
          f"peak traced while decoding {peak / 1e6:.2f} MB")


if __name__ == "__main__":
    main()
