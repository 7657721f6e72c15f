"""Fit time against the amount of data: each method on a few and on many source windows.

    python tools/bench_fit_size.py DS@1.0.0 [--sizes 20,200] [--methods saeda,distill,target-only,coral,dann]

Decodes the version's train and test splits once (32x32 meanstd, lidar -> radar, 2
labelled radar windows per class), then fits every method on a random subset of N train
windows per size (the source windows and the pairs; the labelled target windows stay the
same few) and prints, side by side, the seconds, the optimiser steps and the test accuracy
per size, and the ratio of the seconds to the ratio of the sizes. One torch thread.
Fit time should grow with the data: a 20-window fit takes seconds (TrainConfig.max_repeats).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np
import torch

from saeda_collect.dataset import open_version
from saeda_model.run import RunData, RunSpec, decode_splits, new_method, run_arrays, run_transform
from saeda_model.transform import ViewSpec


def subset(data: RunData, n: int, rng: np.random.Generator) -> RunData:
    """n source windows and n pairs drawn from the run's (the labelled target rows kept)."""
    s = np.sort(rng.choice(len(data.xs), size=min(n, len(data.xs)), replace=False))
    p = np.sort(rng.choice(len(data.xu), size=min(n, len(data.xu)), replace=False))
    return replace(data, xs=data.xs[s], ys=data.ys[s], xu=data.xu[p], xsp=data.xsp[p])


def fit_once(spec: RunSpec, data: RunData) -> tuple[float, int, float]:
    model = new_method(spec, "classification")
    began = time.perf_counter()
    model.fit(data.xs, data.ys, data.xt, data.yt, data.xu, X_source_paired=data.xsp)
    seconds = time.perf_counter() - began
    steps = sum(h["steps"] for h in model.history.values() if isinstance(h, dict) and "steps" in h)
    return seconds, steps, float(np.mean(model.predict(data.x_test) == data.y_test))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset", help="dataset version PATH@VER")
    ap.add_argument("--sizes", default="20,200", help="source windows per fit, comma-separated")
    ap.add_argument("--methods", default="saeda,distill,target-only,coral,dann")
    args = ap.parse_args()
    torch.set_num_threads(1)
    version = open_version(args.dataset)
    spec = RunSpec(version.source, labelled_per_class=2, view=ViewSpec("meanstd", (32, 32)))
    train, _, test = decode_splits(version, run_transform(version, spec), with_val=False)
    full = run_arrays(train, test, spec)
    sizes = [int(s) for s in args.sizes.split(",")]
    print(f"{version.source}: lidar -> radar, {len(full.yt)} labelled radar windows, sizes {sizes} source windows and pairs, 1 thread")
    for method in args.methods.split(","):
        run = replace(spec, method=method)
        rows = [fit_once(run, subset(full, n, np.random.default_rng(0))) for n in sizes]
        cells = "  ".join(f"{n:4d}: {s:6.1f} s {k:5d} steps acc {a:.2f}" for n, (s, k, a) in zip(sizes, rows))
        growth = rows[-1][0] / rows[0][0]
        print(f"{method:12s} {cells}   time x{growth:.1f} for data x{sizes[-1] / sizes[0]:.0f}", flush=True)


if __name__ == "__main__":
    main()
