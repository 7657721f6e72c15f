"""Regenerate the README's measured table (SIMULATED floor data).

    python tools/make_results.py --out results            # captures a fresh simulated dataset first
    python tools/make_results.py --dataset DS@1.0.0 --out results

SAEDA with 5 labelled target windows per class vs TargetOnly with the same labels
and vs each baseline, mean and std over 5 seeds, both directions (lidar -> radar,
radar -> lidar), plus the paper's five columns. Writes the sweep outputs
(cells.csv, table.*, columns.*, curve.png, in OUT/sweep) and results.md (markdown tables, the
timings, and the command) to --out.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import pandas as pd
from rich.console import Console

from saeda_collect.demo_data import build_version, capture_sessions
from saeda_collect.cli.common import progress_bars
from saeda_model.cli.commands import print_tables
from saeda_model.options import parse_method_params
from saeda_model.transform import ViewSpec, parse_size
from saeda_model.sweep import SweepGrid, run_sweep

METHODS = "saeda,distill,target-only,source-only,coral,dann,vada,ape"


def markdown(df: pd.DataFrame) -> str:
    head = "| " + " | ".join(map(str, df.columns)) + " |"
    rule = "|" + "|".join("---" for _ in df.columns) + "|"
    return "\n".join([head, rule] + ["| " + " | ".join(map(str, row)) + " |" for row in df.itertuples(index=False)])


def budget_table(table: pd.DataFrame, budget: int) -> pd.DataFrame:
    at = table[(table["budget"] == budget) & table["direction"].str.contains("->")]
    wide = at.assign(cell=[f"{m:.3f} ± {s:.3f}" for m, s in zip(at["mean"], at["std"])]).pivot(index="method", columns="direction", values="cell")
    return wide.reset_index()


def timings(cells: pd.DataFrame) -> pd.DataFrame:
    fits = cells[cells["direction"].str.contains("->")]
    agg = fits.groupby(["method", "direction"])["seconds"].agg(["mean", "max"]).reset_index()
    return agg.assign(mean=agg["mean"].round(1), max=agg["max"].round(1)).rename(columns={"mean": "mean fit s", "max": "max fit s"})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", help="an existing version PATH@VER (default: capture a new simulated one under --out)")
    ap.add_argument("--seconds", type=float, default=90.0, help="session length when capturing")
    ap.add_argument("--sessions-per-class", type=int, default=3, help="sessions per class when capturing (3+: whole-session splits)")
    ap.add_argument("--out", type=Path, default=Path("results"))
    ap.add_argument("--methods", default=METHODS)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--budget", type=int, default=5)
    ap.add_argument("--size", default="32x32")
    ap.add_argument("--epochs", type=int, default=None, help="cap on epochs per stage (default: to convergence)")
    ap.add_argument("--param", action="append", default=[], help="METHOD.KEY=VALUE (JSON value), e.g. saeda.lr=1e-3; repeatable")
    args = ap.parse_args()
    console, began = Console(), time.perf_counter()
    args.out.mkdir(parents=True, exist_ok=True)
    dataset = args.dataset or build_version(console, args.out / "floor-ds", capture_sessions(console, args.out / "sessions", args.seconds, args.sessions_per_class).labelled)
    grid = SweepGrid.parse(dataset, args.methods, str(args.budget), args.seeds, "lidar->radar,radar->lidar",
                           columns=True, epochs=args.epochs, view=ViewSpec("meanstd", parse_size(args.size)),
                           params=parse_method_params(args.param))  # fmt: skip
    with progress_bars() as progress:
        result = run_sweep(grid, args.out / "sweep", progress=progress)  # a new folder: the sweep refuses a used one
    print_tables(console, result.table, result.columns, result.metric)
    total = time.perf_counter() - began
    text = [
        "# Measured on SIMULATED floor data (not real sensors)",
        f"dataset {dataset}; {args.seeds} seeds; {args.budget} labelled target windows per class; view meanstd {args.size}; 2 CPU cores",
        f"command: python tools/make_results.py {' '.join(sys.argv[1:])}",
        f"total time: {total / 60:.1f} min (sweep {result.seconds / 60:.1f} min)",
        "", f"## accuracy at {args.budget} labelled target windows per class (mean ± std over seeds)", markdown(budget_table(result.table, args.budget)),
        "", "## the paper's five columns", markdown(result.columns) if result.columns is not None else "",
        "", "## training time per fit (seconds, 2 cores)", markdown(timings(result.cells)),
    ]  # fmt: skip
    (args.out / "results.md").write_text("\n".join(text) + "\n")
    console.print("\n".join(text))


if __name__ == "__main__":
    main()
