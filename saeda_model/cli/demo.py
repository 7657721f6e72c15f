"""`saeda demo`: the rig's whole loop on the simulated rig, in a few minutes.

1. capture labelled and unlabelled simulated floor sessions, every one its own scene,
   at simulated time (`saeda capture --simulate --fast`);
2. dataset init / add / tag 1.0.0: whole sessions per split, so every test window comes
   from a scene no training window saw;
3. a Rerun review recording (.rrd) of one session of the version;
4. the rig protocol, lidar -> radar: Distill (the labelled sessions' labels plus the
   unlabelled sessions' pairs) against TargetOnly and SAEDA on the labelled sessions,
   each a run folder (metrics, pictures, checkpoint);
5. the every-label ceiling: the unlabelled sessions labelled afterwards (version
   1.1.0), radar trained with every label of every training session;
then the table (with each run's warnings) and where everything is. Every figure is on
SIMULATED data.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import typer

from saeda_collect.demo_data import build_version, capture_sessions, label_afterwards
from saeda_collect.errors import ConfigError

DEMO_SECONDS = 30.0  # per session: 9 windows
LABELLED, UNLABELLED = 3, 3  # sessions per class: 3 labelled give 1 train, 1 val and 1 test session; 3 unlabelled, the pairs
DEMO_METHODS = "distill,target-only"
# The paper's lr 1e-4 needs several times more epochs than 1e-3 to converge (docs/decisions.md, D-04).
DEMO_PARAMS = {"saeda": {"lr": 1e-3}}
CEILING = "target-only"


def demo(
    out: Path = typer.Option(Path("saeda-demo"), "--out", help="new (or empty) folder for everything the demo writes"),
    seconds: float = typer.Option(DEMO_SECONDS, "--seconds", help="length of each simulated session"),
    labelled: int = typer.Option(LABELLED, "--labelled-sessions", help="labelled sessions per class (3 or more: whole sessions per split)"),
    unlabelled: int = typer.Option(UNLABELLED, "--unlabelled-sessions", help="unlabelled sessions per class: the rig's pairs"),
    methods: str = typer.Option(DEMO_METHODS, "--methods", help="methods to compare under the rig protocol, comma-separated"),
    epochs: int = typer.Option(0, "--epochs", help="cap on epochs per stage (0: each method's own; stages stop at convergence)"),
    size: str = typer.Option("32x32", "--size", help="window images resized to HxW"),
    seed: int = typer.Option(0, "--seed", help="seed of the scenes and of training: each seed is another simulated world"),
) -> None:
    """Capture, curate, review and train on the simulated rig: what the rig's pairs are worth on new scenes."""
    from rich.console import Console

    from saeda_model.run_config import method_class

    if labelled < 3 or unlabelled < 1:
        raise ConfigError(
            f"--labelled-sessions {labelled} --unlabelled-sessions {unlabelled}: the demo needs 3+ labelled (whole-session splits) and 1+ unlabelled per class"
        )
    names = [m.strip() for m in methods.split(",") if m.strip()]
    classes = [method_class(name) for name in names]  # an unknown one is refused before anything is captured
    if not names or any(cls.fuses_sensors for cls in classes):
        raise ConfigError(
            f"--methods {methods!r}: name one or more methods that run on one sensor (one that fuses both needs both at inference)"
        )
    if out.exists() and (not out.is_dir() or any(out.iterdir())):  # never mix two demos, never delete anything
        raise ConfigError(f"--out {out}: already holds files (an earlier demo?); remove it or pick a new folder with --out")
    out.mkdir(parents=True, exist_ok=True)
    console = Console(soft_wrap=True)  # paths and commands stay on one line, whatever the width
    began = time.perf_counter()
    console.print(f"[bold]saeda demo[/bold] in {out}: SIMULATED sensors and surfaces; no figure here is a real-world measurement")
    sessions = capture_sessions(console, out / "sessions", seconds, labelled, unlabelled, seed)
    dataset = build_version(console, out / "floor-ds", sessions.labelled + list(sessions.unlabelled))
    review = write_review_file(console, dataset, out / "review.rrd")
    runs = RigRuns(console, out / "runs", out / "cache", epochs or None, size, seed)
    rows = runs.compare(dataset, names)
    console.print(
        f"5/5 every-label ceiling: the {len(sessions.unlabelled)} unlabelled sessions labelled afterwards (here from the simulator's surface), tag 1.1.0 ..."
    )
    rows.append(runs.ceiling(label_afterwards(out / "floor-ds", sessions.unlabelled, "1.1.0")))
    print_results(console, rows, labelled, unlabelled, seconds)
    robot = out / "runs" / ("distill" if "distill" in names else names[0])
    console.print(f"sessions:  {out / 'sessions'} ({len(sessions.labelled)} labelled, {len(sessions.unlabelled)} unlabelled)")
    console.print(f"dataset:   {dataset}   (saeda dataset info {dataset}; every label: @1.1.0)")
    console.print(f"review:    {review}   (rerun {review})")
    console.print(f"runs:      {out / 'runs'}   (saeda evaluate {robot})")
    console.print(f"radar-only robot: saeda predict {robot} --live --simulate --label wet_tiles --duration 20")
    console.print(f"done in {time.perf_counter() - began:.0f} s. Figures are on simulated data.")


def write_review_file(console: Any, dataset: str, path: Path) -> Path:
    from saeda_collect.review import open_review, write_review

    console.print(f"3/5 review recording of one session of {dataset} ...")
    return Path(write_review(open_review(dataset, label="wet_tiles"), path))


class RigRuns:
    """The demo's runs: lidar -> radar under the rig protocol, every label of the labelled
    sessions, decoded windows cached between runs of one version."""

    def __init__(self, console: Any, folder: Path, cache: Path, epochs: int | None, size: str, seed: int) -> None:
        self.console, self.folder, self.cache, self.epochs, self.size, self.seed = console, folder, cache, epochs, size, seed

    def compare(self, dataset: str, methods: list[str]) -> list[dict[str, Any]]:
        self.console.print(
            f"4/5 rig protocol, lidar -> radar: labels of the labelled sessions, pairs of the unlabelled ones: {', '.join(methods)}"
        )
        return [self.run(dataset, method, method, "rig") for method in methods]

    def ceiling(self, dataset: str) -> dict[str, Any]:
        return self.run(dataset, CEILING, "ceiling", "paper")  # paper protocol, every label: the radar with all the train split's labels

    def run(self, dataset: str, method: str, name: str, protocol: str) -> dict[str, Any]:
        from saeda_model.run import train_run
        from saeda_model.run_config import RunSpec
        from saeda_model.transform import ViewSpec, parse_size

        view = ViewSpec("meanstd", parse_size(self.size))
        spec = RunSpec(
            dataset=dataset,
            source="lidar",
            target="radar",
            method=method,
            labelled_per_class=None,
            seed=self.seed,
            epochs=self.epochs,
            view=view,
            params=DEMO_PARAMS.get(method, {}),
            protocol=protocol,
        )
        with self.console.status(f"    training {name} ..."):
            result = train_run(spec, self.folder / name, cache=self.cache)
        m = result.metrics
        self.console.print(f"    {name:<12} accuracy {m['accuracy']:.3f}  macro F1 {m['macro_f1']:.3f}  ({result.seconds:.0f} s)")
        return {
            "method": name,
            "accuracy": m["accuracy"],
            "macro_f1": m["macro_f1"],
            "seconds": result.seconds,
            "run": result.out,
            "warnings": m.get("warnings", []),
        }


def print_results(console: Any, rows: list[dict[str, Any]], labelled: int, unlabelled: int, seconds: float) -> None:
    """The table, each run's warnings under it (as its metrics.json keeps them)."""
    from rich.table import Table

    title = (
        f"radar accuracy on held-out sessions (scenes never trained on), lidar -> radar, rig protocol: every label of the labelled "
        f"train sessions plus the pairs of {unlabelled} unlabelled sessions per class; ceiling: every label of all of them "
        f"({labelled} labelled sessions per class, {seconds:g} s each; SIMULATED data, one seed)"
    )
    notes = [f"{r['method']}: {w}" for r in rows for w in r["warnings"]]
    table = Table(title=title, caption="\n".join(["warnings:", *notes]) if notes else "warnings: none", caption_justify="left")
    for name in ("method", "accuracy", "macro F1", "train s", "warnings"):
        table.add_column(name)
    for r in rows:
        table.add_row(r["method"], f"{r['accuracy']:.3f}", f"{r['macro_f1']:.3f}", f"{r['seconds']:.0f}", str(len(r["warnings"])))
    console.print(table)
