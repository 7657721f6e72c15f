"""Fit time and accuracy against the amount of data: every method on a few windows and on
the whole train split, each stage trained to a plateau of its held-out loss.

    python tools/bench_fit_size.py DS@1.0.0 [--sizes 20,40,60,all] [--methods saeda,distill,target-only,coral,dann]
                                  [--seeds 0,1,2] [--labelled-per-class 3]

Decodes the version's train and test splits once (32x32 meanstd, lidar -> radar), then
per size N fits every method on N train windows (the source windows and the pairs; "all":
the whole train split) with `--labelled-per-class` labelled radar windows per class, both
drawn by the seed. Prints, per size and method, the test accuracy (mean ± sample std over
the seeds), the mean seconds and optimiser steps, the stages that stopped at their cap
(seeds x stages), and the time against the smallest size's; then, over every fit, the
share of the target bottleneck's units that are constant over the test windows, for fits
that predict one class and for the others (what the collapse warning once read). One
torch thread.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, replace

import numpy as np
import torch

from saeda_collect.dataset import open_version
from saeda_model.run import RunData, decode_splits, new_method, run_arrays, run_transform
from saeda_model.run_config import RunSpec
from saeda_model.transform import ViewSpec


def draw(full: RunData, size: int | None, per_class: int, seed: int) -> RunData:
    """`per_class` labelled target windows per class, `size` source windows and `size` pairs
    (None: all), drawn by `seed` from the train split (the labelled ones left out). Row i
    of `full` is one window in every array: a version whose windows are all labelled."""
    rng = np.random.default_rng([seed, 11])
    labelled = np.concatenate([rng.choice(np.flatnonzero(full.ys == c), per_class, replace=False) for c in np.unique(full.ys)])
    rest = np.setdiff1d(np.arange(len(full.ys)), labelled)
    n = len(rest) if size is None else min(size, len(rest))
    s, p = np.sort(rng.choice(rest, size=n, replace=False)), np.sort(rng.choice(rest, size=n, replace=False))
    return replace(full, xs=full.xs[s], ys=full.ys[s], xt=full.xt[labelled], yt=full.yt[labelled], xu=full.xu[p], xsp=full.xsp[p])


@dataclass
class Fit:
    accuracy: float
    seconds: float
    steps: int
    capped: int  # stages that stopped at their cap
    classes: int  # classes predicted over the test windows
    constant_units: float  # share of the target bottleneck's units constant over the test windows


def fit_once(spec: RunSpec, data: RunData) -> Fit:
    model = new_method(spec, "classification")
    began = time.perf_counter()
    model.fit(data.xs, data.ys, data.xt, data.yt, data.xu, X_source_paired=data.xsp)
    seconds = time.perf_counter() - began
    stages = [h for h in model.history.values() if isinstance(h, dict) and "steps" in h]
    predicted = model.predict(data.x_test)
    constant = float(np.mean(model.embed_target(data.x_test).std(axis=0) < 1e-8))
    return Fit(
        float(np.mean(predicted == data.y_test)),
        seconds,
        sum(h["steps"] for h in stages),
        sum(h["stopped"] == "max_epochs" for h in stages),
        len(set(predicted.tolist())),
        constant,
    )


def cell(fits: list[Fit]) -> str:
    acc = np.array([f.accuracy for f in fits])
    spread = acc.std(ddof=1) if len(acc) > 1 else 0.0  # as the sweep's tables
    per_seed = " ".join(f"{a:.3f}" for a in acc)
    return f"{acc.mean():.3f} ± {spread:.3f} ({per_seed}) {np.mean([f.seconds for f in fits]):6.1f} s {np.mean([f.steps for f in fits]):6.0f} steps {sum(f.capped for f in fits)} capped"


def print_constant_units(fits: list[Fit]) -> None:
    """What the share of constant bottleneck units says about a collapse (one predicted class)."""
    for name, group in (
        ("predicting one class", [f for f in fits if f.classes == 1]),
        ("predicting more", [f for f in fits if f.classes > 1]),
    ):
        shares = np.array([f.constant_units for f in group])
        accuracy = np.array([f.accuracy for f in group])
        if len(group):
            print(
                f"constant bottleneck units, {len(group)} fits {name}: {shares.min():.0%}-{shares.max():.0%} (median {np.median(shares):.0%}); "
                f"accuracy {accuracy.min():.3f}-{accuracy.max():.3f}"
            )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset", help="dataset version PATH@VER")
    ap.add_argument("--sizes", default="20,40,60,all", help="source windows and pairs per fit, comma-separated; all: the train split")
    ap.add_argument("--methods", default="saeda,distill,target-only,coral,dann")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--labelled-per-class", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(1)
    version = open_version(args.dataset)
    spec = RunSpec(dataset=version.address, labelled_per_class=None, view=ViewSpec("meanstd", (32, 32)))
    train, _, test = decode_splits(version, run_transform(version, spec), with_val=False)
    full = run_arrays(train, test, spec)
    if full.xu is None or not len(full.ys) == len(full.yt) == len(full.xu):
        raise SystemExit(f"{version.address}: every train window must be labelled (source, labelled target and pairs row by row)")
    seeds, sizes = [int(s) for s in args.seeds.split(",")], args.sizes.split(",")
    print(f"{version.address}: lidar -> radar, {args.labelled_per_class} labelled radar windows per class, seeds {seeds}, 1 thread")
    every: list[Fit] = []
    for method in args.methods.split(","):
        run = replace(spec, method=method, params={"lr": 1e-3} if method == "saeda" else {})  # as the demo and the README's runs
        first = None
        for size in sizes:
            fits = [
                fit_once(replace(run, seed=seed), draw(full, None if size == "all" else int(size), args.labelled_per_class, seed))
                for seed in seeds
            ]
            seconds = float(np.mean([f.seconds for f in fits]))
            first = first or seconds
            print(f"{method:11s} {size:>4}: {cell(fits)}   time x{seconds / first:.1f} of {sizes[0]}'s", flush=True)
            every.extend(fits)
    print_constant_units(every)


if __name__ == "__main__":
    main()
