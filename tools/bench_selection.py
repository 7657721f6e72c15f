"""Active selection for a label budget: which K windows to label first (SIMULATED data).

    python tools/bench_selection.py DS@1.0.0 [--seeds 5] [--per-class 1,2,3,4,5] [--jobs 2]
        [--strategies random,probcover,margin,disagreement] [--distill-at 1] [--cache DIR] [--json FILE]

The candidates are the version's train-split windows, their labels hidden from the
strategies; the oracle (the dataset's labels) answers each round's picks. Rounds of one
label per class equivalent (K = 8 on the floor task) up to k labels per class; after
each round a radar TargetOnly model trained on the labels so far (the selection's own
fit settings, rounds.FIT_SETTINGS) is scored on the radar windows of the TEST sessions.
With --distill-at, Distill (a lidar teacher on the same K labels, every train window a
pair) is scored at those k for random and the other strategies. Prints mean ± std over
seeds per strategy and k, the gain over random per seed (paired: same seed), and how many
labels each strategy needs to reach random's mean at k. Fits run in --jobs processes of
one torch thread each; decoded windows are kept in --cache.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from saeda_collect.dataset import open_version
from saeda_model.methods.distill import Distill
from saeda_model.run import decode_splits, run_transform
from saeda_model.run_config import RunSpec
from saeda_model.selection.budget import VIEW, split_pool
from saeda_model.selection.rounds import FIT_SETTINGS, STRATEGIES, Fits, select_rounds

DATA: dict[str, Any] = {}  # the decoded pool and test windows, inherited by the forked workers


def rounds_task(name: str, seed: int, sizes: list[int]) -> tuple[str, int, list[list[int]], list[float], float]:
    pool, y, x_test, y_test = DATA["pool"], DATA["y"], DATA["x_test"], DATA["y_test"]
    began = time.perf_counter()
    fits = Fits(pool, seed)
    after = select_rounds(pool, name, sizes, lambda rows: y[rows], seed=seed, fits=fits)
    scores = [float(np.mean(fits.model("student", rows, y[rows]).predict(x_test) == y_test)) for rows in after]
    return name, seed, [r.tolist() for r in after], scores, time.perf_counter() - began


def distill_task(name: str, seed: int, k: int, rows: list[int]) -> tuple[str, int, int, float, float]:
    pool, y, x_test, y_test = DATA["pool"], DATA["y"], DATA["x_test"], DATA["y_test"]
    began, rows_ = time.perf_counter(), np.asarray(rows)
    # The teacher trains on the K labels as the selection's models do (no held-out share of them); the student keeps its own stopping.
    m = Distill(seed=seed, val_fraction=FIT_SETTINGS["val_fraction"]).fit(
        pool.teacher[rows_], y[rows_], pool.student[rows_], y[rows_], pool.student, X_source_paired=pool.teacher
    )
    return name, seed, k, float(np.mean(m.predict(x_test) == y_test)), time.perf_counter() - began


def call(task: tuple[Any, tuple[Any, ...]]) -> Any:
    fn, args = task
    return fn(*args)


def one_thread() -> None:
    torch.set_num_threads(1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset", help="dataset version PATH@VER")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--per-class", default="1,2,3,4,5", help="label budgets, in labels per class equivalent")
    ap.add_argument("--strategies", default="random,probcover,margin,disagreement", help=f"of {', '.join(STRATEGIES)}")
    ap.add_argument("--distill-at", default="", help="budgets (per class) at which Distill is scored too")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes")
    ap.add_argument("--cache", type=Path, default=None, help="folder for decoded windows")
    ap.add_argument("--json", type=Path, default=None, help="write every score here")
    args = ap.parse_args()
    one_thread()
    version = open_version(args.dataset)
    train, _, test = decode_splits(
        version, run_transform(version, RunSpec(dataset=version.address, view=VIEW)), with_val=False, cache=args.cache
    )
    DATA.update(pool=split_pool(version, train), y=train.labels(), x_test=np.asarray(test.arrays("radar")), y_test=test.labels())
    budgets = [int(k) for k in args.per_class.split(",")]
    per_round, strategies, seeds = DATA["pool"].n_classes, args.strategies.split(","), range(args.seeds)
    sizes = [per_round * (b - a) for a, b in zip([0, *budgets[:-1]], budgets, strict=True)]
    print(
        f"{version.address}: {len(DATA['pool'])} candidate windows ({train.table.session_id.nunique()} train sessions), "
        f"{len(DATA['y_test'])} radar test windows, K = {per_round} x k for k = {budgets}, {args.seeds} seeds, "
        f"TargetOnly {FIT_SETTINGS} (SIMULATED)",
        flush=True,
    )
    scores = {n: {k: [0.0] * args.seeds for k in budgets} for n in strategies}
    chosen: dict[str, list[Any]] = {n: [None] * args.seeds for n in strategies}
    distilled: dict[str, dict[int, list[float]]] = {}
    with multiprocessing.get_context("fork").Pool(args.jobs, initializer=one_thread) as workers:
        for name, seed, after, accs, seconds in workers.imap_unordered(
            call, [(rounds_task, (n, s, sizes)) for s in seeds for n in strategies]
        ):
            chosen[name][seed] = after
            for k, a in zip(budgets, accs, strict=True):
                scores[name][k][seed] = a
            print(f"seed {seed} {name:12s} " + " ".join(f"{a:.3f}" for a in accs) + f"   ({seconds:.0f} s)", flush=True)
        report(scores, budgets, per_round)
        print(
            "classes among the first round's picks, per seed: "
            + "; ".join(f"{n} {[len(set(DATA['y'][c[0]])) for c in chosen[n]]}" for n in strategies)
        )
        save(args.json, {"dataset": version.address, "budgets": budgets, "target_only": scores, "chosen": chosen})
        at = [int(k) for k in args.distill_at.split(",") if k]
        tasks = [(n, s, k, chosen[n][s][budgets.index(k)]) for n in unique_picks(chosen, budgets, at) for s in seeds for k in at]
        for name, seed, k, acc, seconds in workers.imap_unordered(call, [(distill_task, t) for t in tasks]):
            distilled.setdefault(name, {}).setdefault(k, []).append(acc)
            print(f"distill seed {seed} {name:12s} k={k} {acc:.3f}   ({seconds:.0f} s)", flush=True)
    for name, by_k in distilled.items():
        print(
            f"Distill {name:12s} "
            + " ".join(f"k={k}: {np.mean(v):.3f} ± {np.std(v):.3f} (TargetOnly {np.mean(scores[name][k]):.3f})" for k, v in by_k.items())
        )
    save(args.json, {"dataset": version.address, "budgets": budgets, "target_only": scores, "distill": distilled, "chosen": chosen})


def unique_picks(chosen: dict[str, list[Any]], budgets: list[int], at: list[int]) -> list[str]:
    """The strategies whose labelled sets at the Distill budgets differ from an earlier one's
    (margin and disagreement start from the cold start's round: one fit serves them)."""
    seen, names = [], []
    for name, per_seed in chosen.items():
        key = [sorted(rounds[budgets.index(k)]) for rounds in per_seed for k in at]
        if key not in seen:
            seen.append(key)
            names.append(name)
    return names


def report(scores: dict[str, dict[int, list[float]]], budgets: list[int], per_round: int) -> None:
    print("\nradar TargetOnly accuracy on the test sessions, mean ± std over seeds (k labels per class equivalent):")
    print(f"{'strategy':12s} " + " ".join(f"{'k=' + str(k):>15s}" for k in budgets))
    for name, by_k in scores.items():
        print(f"{name:12s} " + " ".join(f"{np.mean(v):7.3f} ± {np.std(v):.3f}" for v in by_k.values()))
    if "random" not in scores:
        return
    base = scores["random"]
    print("\ngain over random, paired by seed (mean ± std); labels to reach random's mean at k:")
    for name, by_k in scores.items():
        if name != "random":
            gains = [np.subtract(by_k[k], base[k]) for k in budgets]
            need = [needed(by_k, float(np.mean(base[k])), budgets, per_round) for k in budgets]
            print(
                f"{name:12s} "
                + " ".join(f"{g.mean():+7.3f} ± {g.std():.3f}" for g in gains)
                + "   labels: "
                + ", ".join(f"{k * per_round}->{n}" for k, n in zip(budgets, need, strict=True))
            )


def needed(by_k: dict[int, list[float]], level: float, budgets: list[int], per_round: int) -> str:
    """The fewest labels (of the budgets measured) at which the strategy's mean reaches `level`."""
    for k in budgets:
        if np.mean(by_k[k]) >= level:
            return str(k * per_round)
    return f">{budgets[-1] * per_round}"


def save(path: Path | None, doc: dict[str, Any]) -> None:
    if path is not None:
        path.write_text(json.dumps(doc, indent=1))


if __name__ == "__main__":
    main()
