"""Calibrate the tests' quality claims: each claim's scores over seeds and CPU kernels.

    python tools/calibrate_tests.py saeda baselines distill [--seeds 0-9] [--cpus native,avx2,generic]

A claim is a function of a test module, `scores(seed) -> {metric: value}`, that the test
itself calls for its own few seeds (CLAIMS names them). Another machine trains the same
seed to other weights: its float kernels sum in another order. So each CPU variant runs
in a process of its own with torch's and oneDNN's kernels held to that instruction set
and OpenBLAS told that core type, the round-off a machine without AVX-512 (or without
AVX) gives. Printed per metric: mean, std, min and max over every seed and variant, and
per variant the mean over the test's own seeds, which is what its assertion reads.
A test's margin sits between that spread and what a broken method scores.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

TESTS = Path(__file__).resolve().parent.parent / "tests"
CLAIMS = {  # name -> (test module, scores function, the test's own seeds)
    "saeda": ("test_saeda", "transfer_scores", "SEEDS"),
    "baselines": ("test_baselines", "method_scores", "SEEDS"),
    "distill": ("test_distill", "pair_scores", "SEEDS"),
}
CPUS = {
    "native": {},
    "avx2": {
        "ATEN_CPU_CAPABILITY": "avx2",
        "ONEDNN_MAX_CPU_ISA": "AVX2",
        "MKL_ENABLE_INSTRUCTIONS": "AVX2",
        "OPENBLAS_CORETYPE": "Haswell",
    },
    "generic": {
        "ATEN_CPU_CAPABILITY": "default",
        "ONEDNN_MAX_CPU_ISA": "SSE41",
        "MKL_ENABLE_INSTRUCTIONS": "SSE4_2",
        "OPENBLAS_CORETYPE": "Prescott",
    },
}


def claim_function(name: str):
    module, function, seeds = CLAIMS[name]
    sys.path[:0] = [str(TESTS / "model"), str(TESTS / "helpers")]  # the claim's test module, and the helpers it imports
    loaded = importlib.import_module(module)
    return getattr(loaded, function), tuple(getattr(loaded, seeds))


def seed_list(text: str) -> list[int]:
    """ "0-9" or "0,3,5" -> the seeds."""
    if "-" in text:
        low, high = (int(v) for v in text.split("-"))
        return list(range(low, high + 1))
    return [int(v) for v in text.split(",")]


def worker(name: str, seeds: list[int]) -> None:
    """One JSON line per seed on stdout: {"seed": s, metric: value, ...}."""
    scores, _ = claim_function(name)
    for seed in seeds:
        print(json.dumps({"seed": seed, **scores(seed)}), flush=True)


def run_variant(name: str, seeds: list[int], cpu: str) -> list[dict[str, float]]:
    cmd = [sys.executable, __file__, "--worker", name, "--seeds", ",".join(map(str, seeds))]
    done = subprocess.run(cmd, env=os.environ | CPUS[cpu], capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise SystemExit(f"{name} on {cpu}: {done.stderr.strip().splitlines()[-1]}")
    return [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]


def report(name: str, rows: dict[str, list[dict[str, float]]], own: tuple[int, ...]) -> None:
    metrics = [k for k in next(iter(rows.values()))[0] if k != "seed"]
    print(f"\n{name}: {len(next(iter(rows.values())))} seeds x {len(rows)} CPU variants; the test's seeds {list(own)}")
    print(f"  {'metric':<28} {'mean':>7} {'std':>7} {'min':>7} {'max':>7}   mean over the test's seeds, per variant")
    for metric in metrics:
        values = np.array([r[metric] for variant in rows.values() for r in variant])
        per_variant = {cpu: np.mean([r[metric] for r in variant if r["seed"] in own]) for cpu, variant in rows.items()}
        test_means = "  ".join(f"{cpu} {v:.3f}" for cpu, v in per_variant.items() if not np.isnan(v))
        print(f"  {metric:<28} {values.mean():7.3f} {values.std():7.3f} {values.min():7.3f} {values.max():7.3f}   {test_means}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("claims", nargs="*", default=list(CLAIMS), help=f"of {', '.join(CLAIMS)}")
    ap.add_argument("--seeds", default="0-9", help='"0-9" or "0,3,5"')
    ap.add_argument("--cpus", default=",".join(CPUS), help=f"of {', '.join(CPUS)}")
    ap.add_argument("--rows", action="store_true", help="also print every seed's scores")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    args = ap.parse_args()
    seeds = seed_list(args.seeds)
    if args.worker:
        worker(args.worker, seeds)
        return
    for name in args.claims:
        _, own = claim_function(name)
        rows: dict[str, list[dict[str, float]]] = defaultdict(list)
        for cpu in args.cpus.split(","):
            rows[cpu] = run_variant(name, sorted(set(seeds) | set(own)), cpu)
        report(name, rows, own)
        if args.rows:
            for cpu, variant in rows.items():
                for r in variant:
                    print(f"  {cpu:<8} " + "  ".join(f"{k} {v:.3f}" if k != "seed" else f"seed {v}" for k, v in r.items()))


if __name__ == "__main__":
    main()
