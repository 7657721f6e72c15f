"""`saeda train` under torchrun against one process: N ranks vs 1, same dataset, method and seed.

    python tools/bench_torchrun.py DS@1.0.0 [--method saeda] [--nproc 2] [--labelled-per-class 5] [--epochs N]

The version is decoded once into a temporary `--cache` first, so the runs time training,
not the decode (without a cache, torchrun's ranks would decode a share each). Then
`saeda train` runs as one process and under `torch.distributed.run --standalone
--nproc_per_node=N` (gloo, one torch thread per rank) on that cache, and this prints,
per run: the optimiser steps of all stages (equal when both stop alike), training
rows/s (steps x batch size over the run's fit seconds), wall seconds including the
launch, and the test score, with the ratios N ranks / 1.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

from saeda_collect.dataset import open_version
from saeda_model.options import view_spec
from saeda_model.run import decode_splits, run_transform
from saeda_model.run_config import RunSpec, read_run_config

SAEDA = Path(sys.executable).with_name("saeda")


def warm_cache(dataset: str, labelled_per_class: int, cache: Path) -> None:
    """Decode the splits a run reads into `cache` (the CLI's default view and size)."""
    spec = RunSpec(dataset=dataset, labelled_per_class=labelled_per_class or None, view=view_spec("meanstd", "32x32"))
    version = open_version(dataset)
    decode_splits(version, run_transform(version, spec), with_val=spec.labelled_per_class is None, cache=cache)


def run(args: argparse.Namespace, out: Path, cache: Path, nproc: int) -> dict[str, float]:
    """One `saeda train`; its steps, training rows/s, wall seconds and score."""
    launcher = (
        [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc_per_node={nproc}"] if nproc > 1 else [sys.executable]
    )
    train = [
        str(SAEDA),
        "train",
        args.dataset,
        "--method",
        args.method,
        "--labelled-per-class",
        str(args.labelled_per_class),
        "--cache",
        str(cache),
        "--out",
        str(out),
    ] + (["--epochs", str(args.epochs)] if args.epochs else [])
    began = time.perf_counter()
    subprocess.run([*launcher, *train], env=os.environ | {"OMP_NUM_THREADS": "1"}, check=True, capture_output=True)
    wall = time.perf_counter() - began
    metrics = json.loads((out / "metrics.json").read_text())
    batch = read_run_config(out).hyper_parameters["batch_size"]
    history = torch.load(out / "model.pt", weights_only=True)["history"]
    steps = sum(h["steps"] for h in history.values() if isinstance(h, dict) and "steps" in h)
    score = metrics["accuracy"] if metrics["kind"] == "classification" else metrics["r2"]
    return {"steps": steps, "rows/s": steps * batch / metrics["fit_seconds"], "wall s": wall, "score": score}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset", help="dataset version PATH@VER")
    ap.add_argument("--method", default="saeda")
    ap.add_argument("--nproc", type=int, default=2)
    ap.add_argument("--labelled-per-class", type=int, default=5)
    ap.add_argument("--epochs", type=int, default=None)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        cache = Path(folder) / "cache"
        warm_cache(args.dataset, args.labelled_per_class, cache)
        one = run(args, Path(folder) / "one", cache, 1)
        many = run(args, Path(folder) / "many", cache, args.nproc)
    labels = f"{args.labelled_per_class} labelled per class" if args.labelled_per_class else "every label"
    print(f"{args.method} on {args.dataset}, {labels}, decoded windows from a cache, 1 torch thread per process")
    print(f"{'':10s} {'1 process':>10s} {f'{args.nproc} ranks':>10s} {'ratio':>7s}")
    for key in one:
        print(f"{key:10s} {one[key]:10.3f} {many[key]:10.3f} {many[key] / one[key] if one[key] else float('nan'):6.2f}x")


if __name__ == "__main__":
    main()
