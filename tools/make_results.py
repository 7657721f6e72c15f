"""Regenerate the README's measured table (SIMULATED floor data).

    python tools/make_results.py --out results            # captures a fresh simulated dataset first
    python tools/make_results.py --dataset DS@1.0.0 --out results
    python tools/make_results.py --out results --readme   # README.md's blocks from results/results.json

SAEDA with 5 labelled target windows per class vs TargetOnly with the same labels
and vs each baseline, mean and std over 5 seeds, both directions (lidar -> radar,
radar -> lidar), plus the paper's five columns. Writes the sweep outputs
(cells.csv, table.*, columns.*, curve.png, in OUT/sweep), results.json (the tables and
how they were made) and results.md (the same as markdown) to --out.

`--readme [PATH]` runs nothing: it rewrites each block of the README (default README.md)
that sits between `<!-- results:NAME -->` and `<!-- /results -->`, where NAME is one of
results.json's tables (accuracy, columns, timings), so that no figure there is retyped.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from pathlib import Path
from typing import Any

import pandas as pd
from rich.console import Console

from saeda_collect.cli.common import progress_bars
from saeda_collect.demo_data import build_version, capture_sessions

# saeda_model's modules are imported where a sweep runs: `--readme` rewrites the README on
# a lab install too, and the tests import this file without torch.
ROOT = Path(__file__).resolve().parents[1]
METHODS = "saeda,distill,target-only,source-only,coral,dann,vada,ape"
RESULTS = "results.json"
BLOCK = re.compile(r"(<!-- results:(?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- /results -->)", re.DOTALL)
HEADINGS = {  # results.md's heading of each table
    "accuracy": "accuracy at {budget} labelled target windows per class (mean ± std over seeds)",
    "columns": "the paper's five columns",
    "timings": "training time per fit (seconds, 2 cores)",
}


def markdown(table: dict[str, Any]) -> str:
    """A results table ({"columns": [...], "rows": [[...], ...]}) as a markdown table."""
    head = "| " + " | ".join(map(str, table["columns"])) + " |"
    rule = "|" + "|".join("---" for _ in table["columns"]) + "|"
    return "\n".join([head, rule] + ["| " + " | ".join(map(str, row)) + " |" for row in table["rows"]])


def table_doc(df: pd.DataFrame) -> dict[str, Any]:
    return {"columns": [str(c) for c in df.columns], "rows": df.astype(object).values.tolist()}


def budget_table(table: pd.DataFrame, budget: int) -> pd.DataFrame:
    at = table[(table["budget"] == budget) & table["direction"].str.contains("->")]
    wide = at.assign(cell=[f"{m:.3f} ± {s:.3f}" for m, s in zip(at["mean"], at["std"], strict=True)]).pivot(
        index="method", columns="direction", values="cell"
    )
    return wide.reset_index()


def timings(cells: pd.DataFrame) -> pd.DataFrame:
    fits = cells[cells["direction"].str.contains("->")]
    agg = fits.groupby(["method", "direction"])["seconds"].agg(["mean", "max"]).reset_index()
    return agg.assign(mean=agg["mean"].round(1), max=agg["max"].round(1)).rename(columns={"mean": "mean fit s", "max": "max fit s"})


def provenance(results: dict[str, Any]) -> str:
    """The line under each table: the command that made it and what it measured."""
    seeds = f"{results['seeds']} seed" + ("s" if results["seeds"] != 1 else "")
    return (
        f"`{results['command']}`: dataset {results['dataset']}, {seeds}, view meanstd {results['size']}, "
        f"{results['total_min']:.1f} min on 2 CPU cores (SIMULATED floor data)."
    )


def block(results: dict[str, Any], name: str) -> str:
    return markdown(results["tables"][name]) + "\n\n" + provenance(results) + "\n"


def results_md(results: dict[str, Any]) -> str:
    text = ["# Measured on SIMULATED floor data (not real sensors)", "", provenance(results)]
    for name in results["tables"]:
        text += ["", "## " + HEADINGS[name].format(budget=results["budget"]), markdown(results["tables"][name])]
    return "\n".join(text) + "\n"


def rewrite_readme(text: str, results: dict[str, Any]) -> tuple[str, list[str]]:
    """`text` with each marked block whose name results.json holds rewritten, and those names.
    A README without one such block is an error: the markers or the results are not the ones meant."""
    names = [m["name"] for m in BLOCK.finditer(text) if m["name"] in results["tables"]]
    if not names:
        held = ", ".join(results["tables"])
        raise SystemExit(f"error: the README marks none of the results' tables ({held}) with <!-- results:NAME --> ... <!-- /results -->")
    rewritten = BLOCK.sub(lambda m: m[1] + block(results, m["name"]) + m[4] if m["name"] in results["tables"] else m[0], text)
    return rewritten, names


def read_results(path: Path) -> dict[str, Any]:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise SystemExit(
            f"error: {path}: no results to write into the README; run tools/make_results.py --out {path.parent} first"
        ) from None


def display_names(df: pd.DataFrame) -> pd.DataFrame:
    """Methods by their class names (target-only -> TargetOnly), as the README writes them."""
    from saeda_model.methods.registry import METHODS, registered_class

    return df.assign(method=[registered_class(m).__name__ if m in METHODS else m for m in df["method"]])


def measure(args: argparse.Namespace) -> dict[str, Any]:
    """Capture (unless --dataset), sweep, and return results.json's document."""
    from saeda_model.cli.commands import print_tables
    from saeda_model.options import parse_method_params
    from saeda_model.sweep import SweepGrid, run_sweep
    from saeda_model.transform import ViewSpec, parse_size

    console, began = Console(), time.perf_counter()
    dataset = args.dataset or build_version(
        console, args.out / "floor-ds", capture_sessions(console, args.out / "sessions", args.seconds, args.sessions_per_class).labelled
    )
    grid = SweepGrid.parse(
        dataset,
        args.methods,
        str(args.budget),
        args.seeds,
        "lidar->radar,radar->lidar",
        columns=True,
        epochs=args.epochs,
        view=ViewSpec("meanstd", parse_size(args.size)),
        params=parse_method_params(args.param),
    )
    with progress_bars() as progress:
        result = run_sweep(grid, args.out / "sweep", progress=progress)  # a new folder: the sweep refuses a used one
    print_tables(console, result.table, result.columns, result.metric)
    tables = {"accuracy": table_doc(display_names(budget_table(result.table, args.budget)))}
    if result.columns is not None:
        tables["columns"] = table_doc(display_names(result.columns))
    tables["timings"] = table_doc(display_names(timings(result.cells)))
    return {
        "command": f"python tools/make_results.py {' '.join(sys.argv[1:])}".strip(),
        "dataset": str(dataset),
        "seeds": args.seeds,
        "budget": args.budget,
        "size": args.size,
        "metric": result.metric,
        "total_min": (time.perf_counter() - began) / 60,
        "sweep_min": result.seconds / 60,
        "tables": tables,
    }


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
    ap.add_argument(
        "--readme",
        type=Path,
        nargs="?",
        const=ROOT / "README.md",
        help="rewrite this README's results blocks from OUT/results.json; run nothing",
    )
    args = ap.parse_args()
    if args.readme:
        text, names = rewrite_readme(args.readme.read_text(), read_results(args.out / RESULTS))
        args.readme.write_text(text)
        print(f"{args.readme}: rewrote {', '.join(names)} from {args.out / RESULTS}")
        return
    args.out.mkdir(parents=True, exist_ok=True)
    results = measure(args)
    (args.out / RESULTS).write_text(json.dumps(results, indent=2, ensure_ascii=False) + "\n")
    (args.out / "results.md").write_text(results_md(results))
    print(results_md(results))


if __name__ == "__main__":
    main()
