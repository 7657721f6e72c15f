"""`saeda demo`: the whole loop on the simulated rig, in a few minutes.

1. capture one simulated floor session per class (all 8 at once, each its own
   `saeda capture --simulate` process, real-time paced as on the robot);
2. dataset init / add / tag 1.0.0 (time-block splits: one session per class);
3. a Rerun review recording (.rrd) of one session of the version;
4. SAEDA and Distill (which learns from the sessions' paired lidar + radar windows)
   lidar -> radar next to the baselines at 5 labelled radar windows per class, each a
   run folder (metrics, pictures, checkpoint);
5. the table, and where everything is. Every figure is on SIMULATED data.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import typer

from saeda_collect.demo_data import build_version, capture_all
from saeda_collect.errors import ConfigError

DEMO_SECONDS = 60.0  # 60 s per class: ~12 windows, 8 of them train
DEMO_METHODS = "saeda,distill,target-only,source-only,coral,dann"  # VADA and APE: in `saeda sweep` (the slowest fits)
# The paper's lr 1e-4 needs several times more epochs than 1e-3 to converge
# (docs/decisions.md); the demo caps epochs to stay within minutes, so SAEDA's
# autoencoders get 1e-3.
DEMO_EPOCHS, DEMO_PARAMS = 60, {"saeda": {"lr": 1e-3}}


def demo(
    out: Path = typer.Option(Path("saeda-demo"), "--out", help="new (or empty) folder for everything the demo writes"),
    seconds: float = typer.Option(DEMO_SECONDS, "--seconds", help="length of each simulated session (one per class)"),
    methods: str = typer.Option(DEMO_METHODS, "--methods", help="methods to compare, comma-separated"),
    labelled_per_class: int = typer.Option(5, "--labelled-per-class", help="labelled radar windows per class"),
    epochs: int = typer.Option(DEMO_EPOCHS, "--epochs", help="cap on epochs per stage (0: train every stage to convergence)"),
    size: str = typer.Option("32x32", "--size", help="window images resized to HxW"),
    seed: int = typer.Option(0, "--seed", help="seed of the labelled draw and of training"),
) -> None:
    """Capture, curate, review and train on the simulated rig: SAEDA lidar -> radar vs the baselines."""
    from rich.console import Console

    if out.exists() and (not out.is_dir() or any(out.iterdir())):  # never mix two demos, never delete anything
        raise ConfigError(f"--out {out}: already holds files (an earlier demo?); remove it or pick a new folder with --out")
    out.mkdir(parents=True, exist_ok=True)
    console = Console(soft_wrap=True)  # paths and commands stay on one line, whatever the width
    began = time.perf_counter()
    console.print(f"[bold]saeda demo[/bold] in {out}: SIMULATED sensors and surfaces; no figure here is a real-world measurement")
    sessions = capture_all(console, out / "sessions", seconds)
    dataset = build_version(console, out / "floor-ds", sessions)
    review = write_review_file(console, dataset, out / "review.rrd")
    rows = train_all(console, dataset, out / "runs", [m.strip() for m in methods.split(",") if m.strip()], labelled_per_class, epochs or None, size, seed)
    print_results(console, rows, labelled_per_class)
    console.print(f"sessions:  {out / 'sessions'} ({len(sessions)})")
    console.print(f"dataset:   {dataset}   (saeda dataset info {dataset})")
    console.print(f"review:    {review}   (rerun {review})")
    console.print(f"runs:      {out / 'runs'}   (saeda evaluate {out / 'runs' / 'saeda'})")
    console.print(f"radar-only robot: saeda predict {out / 'runs' / 'saeda'} --live --simulate --label wet_tiles --duration 20")
    console.print(f"done in {time.perf_counter() - began:.0f} s. Figures are on simulated data.")


def write_review_file(console: Any, dataset: str, path: Path) -> Path:
    from saeda_collect.review import open_review, write_review

    console.print(f"3/4 review recording of one session of {dataset} ...")
    return Path(write_review(open_review(dataset, label="wet_tiles"), path))


def train_all(console: Any, dataset: str, runs: Path, methods: list[str], per_class: int, epochs: int | None, size: str, seed: int) -> list[dict[str, Any]]:
    from saeda_model.transform import ViewSpec, parse_size
    from saeda_model.run import RunSpec, train_run

    console.print(f"4/4 lidar -> radar with {per_class} labelled radar windows per class: {', '.join(methods)}")
    rows = []
    for method in methods:
        view = ViewSpec("meanstd", parse_size(size))
        spec = RunSpec(dataset, "lidar", "radar", method, per_class, seed, epochs, view, DEMO_PARAMS.get(method, {}))
        with console.status(f"    training {method} ..."):
            result = train_run(spec, runs / method)
        m = result.metrics
        console.print(f"    {method:<12} accuracy {m['accuracy']:.3f}  macro F1 {m['macro_f1']:.3f}  ({result.seconds:.0f} s)")
        rows.append({"method": method, "accuracy": m["accuracy"], "macro_f1": m["macro_f1"], "seconds": result.seconds, "run": result.out})
    return rows


def print_results(console: Any, rows: list[dict[str, Any]], per_class: int) -> None:
    from rich.table import Table

    table = Table(title=f"radar test windows, lidar -> radar, {per_class} labelled radar windows per class (SIMULATED data, one seed)")
    for name in ("method", "accuracy", "macro F1", "train s", "run folder"):
        table.add_column(name)
    for r in rows:
        table.add_row(r["method"], f"{r['accuracy']:.3f}", f"{r['macro_f1']:.3f}", f"{r['seconds']:.0f}", str(r["run"]))
    console.print(table)
