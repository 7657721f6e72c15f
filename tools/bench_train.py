"""Training throughput from a dataset version vs the same model fed from memory.

    python tools/bench_train.py DEMO/floor-ds@1.0.0 [--sensor radar] [--epochs 5] [--size 32x32]

Trains the paper's encoder + a classifier head (Adam, batch 32) on the train split
(a) through `saeda_model.data.paired_loader` over a `WindowDataset` and (b) from
one in-memory float32 numpy array of the same windows, same seed, same steps. The
first dataset epoch decodes every window (reported on its own); later epochs read
the in-memory cache. Prints windows/s of both and their ratio (target >= 0.9).
Both are timed twice, alternating, and the best of each is kept.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from saeda_model.data import ViewSpec, WindowDataset, paired_loader, parse_size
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


def epoch_from_loader(model, opt, loader, sensor: str, codes: dict) -> int:
    n = 0
    for batch, labels in loader:
        step(model, opt, batch[sensor], torch.tensor([codes[v] for v in labels]))
        n += len(labels)
    return n


def epoch_from_memory(model, opt, x: np.ndarray, y: np.ndarray, rng: np.random.Generator, batch: int = 32) -> int:
    order = rng.permutation(len(x))
    for start in range(0, len(x), batch):
        idx = order[start : start + batch]
        step(model, opt, torch.from_numpy(x[idx]), torch.from_numpy(y[idx]))
    return len(x)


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

    ds = WindowDataset(args.dataset, [args.sensor], split="train", spec=ViewSpec(args.view, parse_size(args.size)))
    codes = {v: i for i, v in enumerate(sorted(set(ds.labels().tolist())))}
    loader = paired_loader(ds, batch_size=32, shuffle=True, seed=0)
    model, opt = make_model(tuple(ds.images(0)[args.sensor].shape), len(codes))
    cold = timed(lambda: epoch_from_loader(model, opt, loader, args.sensor, codes), 1)
    x, y = ds.arrays(args.sensor), np.array([codes[v] for v in ds.labels()], dtype=np.int64)
    model_m, opt_m = make_model(x.shape[1:], len(codes))
    rng = np.random.default_rng(0)
    # Alternate the two and keep the best of each: a shared machine's load comes and goes.
    warm = memory = 0.0
    for _ in range(2):
        warm = max(warm, timed(lambda: epoch_from_loader(model, opt, loader, args.sensor, codes), args.epochs))
        memory = max(memory, timed(lambda: epoch_from_memory(model_m, opt_m, x, y, rng), args.epochs))
    print(f"{len(ds)} train windows of {args.sensor} {tuple(x.shape[1:])}, {args.epochs} epochs, batch 32, 1 torch thread")
    print(f"dataset, first epoch (decodes every window): {cold:9.1f} windows/s")
    print(f"dataset, cached epochs:                      {warm:9.1f} windows/s")
    print(f"in-memory numpy array:                       {memory:9.1f} windows/s")
    print(f"ratio dataset / memory: {warm / memory:.2f} (target >= 0.9)")


if __name__ == "__main__":
    main()
