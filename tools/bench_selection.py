"""Active selection for a label budget: which K windows to label first (SIMULATED data).

    python tools/bench_selection.py DS@1.0.0 [--seeds 5] [--per-class 1,2,3,4,5]
        [--strategies random,typiclust,probcover,margin,disagreement] [--distill-at 1,5] [--cache DIR] [--json FILE]

The candidates are the version's train-split windows, their labels hidden from the
strategies; the oracle (the dataset's labels) answers each round's picks. Rounds of
one label per class equivalent (K = 8 on the floor task) up to k labels per class;
after each round a radar TargetOnly model trained on the labels so far is scored on the
radar windows of the TEST sessions. With --distill-at, Distill (a lidar teacher on the
same K labels, every train window a pair) is scored at those k for random and for each
strategy that beat it. Prints mean ± std over seeds per strategy and k, the gain over
random per seed (paired: same seed, same training), and how many labels each strategy
needs to reach random's accuracy at k. One torch thread; decoded windows from --cache.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from saeda_collect.dataset import open_version
from saeda_collect.windows import WindowParams
from saeda_model.methods.distill import Distill
from saeda_model.run import RunSpec, decode_splits, run_transform
from saeda_model.selection.rounds import FIT_SETTINGS, STRATEGIES, Fits, Pool, select_rounds
from saeda_model.selection.strategies import Overlaps
from saeda_model.transform import ViewSpec


def pool_of(version, train) -> Pool:
    table = train.table
    overlaps = Overlaps(table["session_id"].astype("category").cat.codes.to_numpy(), table["start_s"].to_numpy(float),
                        WindowParams.from_dict(version.attrs["window_params"]).length_s)  # fmt: skip
    return Pool(np.asarray(train.arrays("lidar")), np.asarray(train.arrays("radar")), overlaps, len(version.task.labels))


def accuracy(model, x: np.ndarray, y: np.ndarray) -> float:
    return float(np.mean(model.predict(x) == y))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset", help="dataset version PATH@VER")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--per-class", default="1,2,3,4,5", help="label budgets, in labels per class equivalent")
    ap.add_argument("--strategies", default=",".join(STRATEGIES))
    ap.add_argument("--distill-at", default="", help="budgets (per class) at which Distill is scored too")
    ap.add_argument("--distill-seeds", type=int, default=None, help="seeds of the Distill fits (default: --seeds)")
    ap.add_argument("--cache", type=Path, default=None, help="folder for decoded windows")
    ap.add_argument("--json", type=Path, default=None, help="write every score here")
    args = ap.parse_args()
    torch.set_num_threads(1)
    version = open_version(args.dataset)
    spec = RunSpec(version.source, view=ViewSpec("meanstd", (32, 32)))
    train, _, test = decode_splits(version, run_transform(version, spec), with_val=False, cache=args.cache)
    pool, y = pool_of(version, train), train.labels()
    x_test, y_test = np.asarray(test.arrays("radar")), test.labels()
    budgets = [int(k) for k in args.per_class.split(",")]
    per_round = pool.n_classes
    sizes = [per_round * (b - a) for a, b in zip([0, *budgets[:-1]], budgets)]
    strategies = args.strategies.split(",")
    print(f"{version.source}: {len(pool)} candidate windows ({len(set(train.table.session_id))} train sessions), "
          f"{len(y_test)} radar test windows, K = {per_round} x k for k = {budgets}, {args.seeds} seeds (SIMULATED)", flush=True)  # fmt: skip
    scores: dict[str, dict[int, list[float]]] = {name: {k: [] for k in budgets} for name in strategies}
    chosen: dict[str, list[list[list[int]]]] = {name: [] for name in strategies}
    for seed in range(args.seeds):
        fits = Fits(pool, seed)  # shared by the strategies: one labelled set, one model
        for name in strategies:
            began = time.perf_counter()
            after = select_rounds(pool, name, sizes, lambda rows: y[rows], seed=seed, fits=fits)
            chosen[name].append([r.tolist() for r in after])
            for k, rows in zip(budgets, after):
                scores[name][k].append(accuracy(fits.model("student", rows, y[rows]), x_test, y_test))
            cells = " ".join(f"{v[-1]:.3f}" for v in scores[name].values())
            print(f"seed {seed} {name:12s} {cells}   ({time.perf_counter() - began:.0f} s)", flush=True)
    report(scores, budgets, per_round)
    save(args.json, {"dataset": version.source, "budgets": budgets, "target_only": scores, "chosen": chosen})
    distilled = distill_scores(args, pool, y, x_test, y_test, chosen, scores, budgets)
    save(args.json, {"dataset": version.source, "budgets": budgets, "target_only": scores, "distill": distilled, "chosen": chosen})


def save(path: Path | None, doc: dict) -> None:
    if path is not None:
        path.write_text(json.dumps(doc, indent=1))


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
        if name == "random":
            continue
        gains = [np.subtract(by_k[k], base[k]) for k in budgets]
        need = [needed(by_k, np.mean(base[k]), budgets, per_round) for k in budgets]
        print(f"{name:12s} " + " ".join(f"{g.mean():+7.3f} ± {g.std():.3f}" for g in gains) + "   labels: " + ", ".join(f"{k * per_round}->{n}" for k, n in zip(budgets, need)))


def needed(by_k: dict[int, list[float]], level: float, budgets: list[int], per_round: int) -> str:
    """The fewest labels (of the budgets measured) at which the strategy's mean reaches `level`."""
    for k in budgets:
        if np.mean(by_k[k]) >= level:
            return str(k * per_round)
    return f">{budgets[-1] * per_round}"


def distill_scores(args, pool: Pool, y, x_test, y_test, chosen, scores, budgets) -> dict[str, dict[int, list[float]]]:
    """Distill at --distill-at for random and every strategy whose mean beats random's at the last budget."""
    at = [int(k) for k in args.distill_at.split(",") if k]
    if not at or "random" not in scores:
        return {}
    last = budgets[-1]
    names = ["random"] + [n for n in scores if n != "random" and np.mean(scores[n][last]) > np.mean(scores["random"][last])]
    out: dict[str, dict[int, list[float]]] = {n: {k: [] for k in at} for n in names}
    for n in names:
        for seed, rounds in enumerate(chosen[n][: args.distill_seeds]):
            for k in at:
                rows = np.asarray(rounds[budgets.index(k)])
                began = time.perf_counter()
                m = Distill(seed=seed, **FIT_SETTINGS).fit(pool.teacher[rows], y[rows], pool.student[rows], y[rows], pool.student, X_source_paired=pool.teacher)
                out[n][k].append(accuracy(m, x_test, y_test))
                print(f"distill seed {seed} {n:12s} k={k} {out[n][k][-1]:.3f}   ({time.perf_counter() - began:.0f} s)", flush=True)
    print("\nradar Distill accuracy (lidar teacher on the same labels, every train window a pair), mean ± std:")
    for n, by_k in out.items():
        cells = " ".join(f"k={k}: {np.mean(v):.3f} ± {np.std(v):.3f} (TargetOnly {np.mean(scores[n][k]):.3f})" for k, v in by_k.items())
        print(f"{n:12s} {cells}")
    return out


if __name__ == "__main__":
    main()
