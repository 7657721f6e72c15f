"""`saeda train | evaluate | predict | sweep`: the trainer side on the command line.

Command bodies only parse options and call the library (imported inside the commands:
torch is heavy, and on a lab install absent; see saeda_model/cli/__init__.py).
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import typer

from saeda_collect.cli.common import progress_bars
from saeda_collect.errors import ConfigError
from saeda_model.methods.registry import METHODS

SOURCE = typer.Option("lidar", "--source", help="the sensor whose labels are all used")
TARGET = typer.Option("radar", "--target", help="the sensor the model will run on (few labels)")
SEED = typer.Option(0, "--seed", help="seed of the labelled draw and of training")
EPOCHS = typer.Option(None, "--epochs", help="cap on epochs per training stage (default: the method's; stages stop at convergence)")
VIEW = typer.Option(
    "meanstd",
    "--view",
    help="window image: meanstd (temporal mean + std, + valid-return fraction for the lidar) or stack (frames as channels)",
)
# 32x32 by default: on native lidar frames (60x160) one small-data SAEDA fit took 4x
# as long (docs/decisions.md, D-01); "native" keeps each sensor's size.
SIZE = typer.Option("32x32", "--size", help="resize window images to HxW, or 'native' to keep each sensor's size")
PARAM = typer.Option([], "--param", help="extra method setting KEY=VALUE (VALUE as JSON), repeatable, e.g. --param beta=0.5")
PROTOCOL = typer.Option(
    "paper",
    "--protocol",
    help="paper: every source label, k target labels per class, every train window a pair; rig: labelled sessions give the labels, unlabelled sessions (capture --unlabelled) the pairs",
)
CACHE = typer.Option(
    None, "--cache", help="folder for decoded windows, keyed by the version's snapshot: later runs on the same version skip decoding"
)
# The registry's names (a lab install, without torch, lists them too); what a method can do is its class's.
METHOD_NAMES = ", ".join(METHODS)
HIDE = typer.Option(
    0,
    "--hide-sessions",
    help="--protocol rig: treat this many labelled train sessions per class as unlabelled (their labels hidden), to compare pairs with labels",
)


@contextlib.contextmanager
def training_progress(console: Any = None, get_time: Any = None) -> Iterator[tuple[Any, Any]]:
    """(per-epoch callback, per-window callback) drawing rich progress bars. A stage that
    converges stops before its epoch cap, so its bar never completes: its clock is
    stopped by hand, at its last epoch, when the next stage reports or the bars close."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, transient=False, console=console, get_time=get_time) as bars:
        tasks: dict[str, Any] = {}
        stages = _StageClocks(bars)

        def on_window(split: str, done: int, total: int) -> None:
            if split not in tasks:
                tasks[split] = bars.add_task(f"decode {split} windows", total=total)
            bars.update(tasks[split], completed=done)
            stages.last_report = bars.get_time()

        def on_epoch(stage: str, epoch: int, max_epochs: int, train_loss: float, val_loss: float) -> None:
            if stage not in tasks:
                tasks[stage] = stages.begin(stage, max_epochs)
            bars.update(tasks[stage], completed=epoch, description=f"{stage} loss {val_loss:.4f}")
            stages.last_report = bars.get_time()

        try:
            yield on_epoch, on_window
        finally:
            stages.stop_running()


class _StageClocks:
    """The training stages' bars, run one after another: a stage starts where the last
    report (the previous stage's last epoch, or decoding) left off and ends at its own
    last epoch; the time after the fit (predictions, pictures) is no stage's."""

    def __init__(self, bars: Any) -> None:
        self.bars, self.last_report, self.running = bars, bars.get_time(), None

    def begin(self, stage: str, max_epochs: int) -> Any:
        self.stop_running()
        task_id = self.bars.add_task(stage, total=max_epochs)
        self._task(task_id).start_time = self.last_report
        self.running = task_id
        return task_id

    def stop_running(self) -> None:
        if self.running is not None:
            self.bars.stop_task(self.running)
            self._task(self.running).stop_time = self.last_report
            self.running = None

    def _task(self, task_id: Any) -> Any:
        return next(task for task in self.bars.tasks if task.id == task_id)


def train_command(
    dataset: str = typer.Argument(..., help="dataset version PATH@1.0.0 (or a .zarr.zip pack)"),
    out: Path = typer.Option(..., "--out", help="the new run folder"),
    source: str = SOURCE,
    target: str = TARGET,
    method: str = typer.Option("saeda", "--method", help=f"one of {METHOD_NAMES} (one that fuses both sensors runs in `saeda sweep` only)"),
    labelled_per_class: int = typer.Option(5, "--labelled-per-class", help="labelled target windows per class (0: all of the train split)"),
    seed: int = SEED,
    epochs: int | None = EPOCHS,
    view: str = VIEW,
    size: str | None = SIZE,
    param: list[str] = PARAM,
    protocol: str = PROTOCOL,
    hide_sessions: int = HIDE,
    cache: Path | None = CACHE,
    device: str = typer.Option("cpu", "--device", help="cpu, or cuda (under torchrun: one GPU per process, nccl)"),
) -> None:
    """Train one method and write a run folder (config, metrics, pictures, checkpoint).

    Under torchrun (torchrun --nproc_per_node=N "$(command -v saeda)" train ...) the N
    processes train one model on the same global minibatches, each its share of every
    batch; rank 0 writes the run folder and draws the progress bars."""
    from saeda_model import distributed
    from saeda_model.options import parse_params, view_spec
    from saeda_model.run import train_run
    from saeda_model.run_config import RunSpec

    params = parse_params(param) | ({} if device == "cpu" else {"device": check_device(device)})
    spec = RunSpec(
        dataset=dataset,
        source=source,
        target=target,
        method=method,
        labelled_per_class=labelled_per_class or None,
        seed=seed,
        epochs=epochs,
        view=view_spec(view, size),
        params=params,
        protocol=protocol,
        hidden_sessions=hide_sessions,
    )
    with distributed.process_group(params.get("device", "cpu")):
        if not distributed.is_main():  # the other ranks train silently: rank 0 reports
            train_run(spec, out, cache=cache)
            return
        with training_progress() as (progress, on_window):
            result = train_run(spec, out, progress=progress, on_window=on_window, cache=cache)
    say_warnings(result.metrics)
    typer.echo(f"{method} {source} -> {target}: {_summary(result.metrics)} in {result.seconds:.1f} s")
    typer.echo(f"run folder: {result.out} ({', '.join(result.files)})")


def say_warnings(metrics: dict[str, Any]) -> None:
    """A run's or a score's warnings, one line each on stderr."""
    for warning in metrics.get("warnings", []):
        typer.echo(f"warning: {warning}", err=True)


def check_device(device: str) -> str:
    """'cuda' where this machine has a CUDA GPU; anything else is a ConfigError."""
    import torch

    if device != "cuda":
        raise ConfigError(f"--device {device!r}: use cpu or cuda")
    if not torch.cuda.is_available():
        raise ConfigError("--device cuda: torch sees no CUDA GPU on this machine (a CPU build of torch, or no driver); use --device cpu")
    return device


def _summary(metrics: dict[str, Any]) -> str:
    if metrics["kind"] == "regression":
        return f"R^2 {metrics['r2']:.3f}, MSE {metrics['mse']:.3f}, MAE {metrics['mae']:.3f} on {metrics['n']} test windows"
    return f"accuracy {metrics['accuracy']:.3f}, macro F1 {metrics['macro_f1']:.3f} on {metrics['n']} test windows"


def evaluate_command(
    run: Path = typer.Argument(..., help="a run folder written by saeda train"),
    dataset: str | None = typer.Option(None, "--dataset", help="score on this version's test split instead of the run's"),
    as_json: bool = typer.Option(False, "--json", help="print the metrics as JSON"),
) -> None:
    """Score a trained run on a test split (its own dataset version by default)."""
    from saeda_model.evaluate import evaluate_run

    metrics = evaluate_run(run, dataset)
    say_warnings(metrics)
    typer.echo(
        json.dumps(metrics, indent=2)
        if as_json
        else f"{metrics['method']} {metrics['direction']} on {metrics['dataset']}: {_summary(metrics)}"
    )


def predict_command(
    run: Path = typer.Argument(..., help="a run folder written by saeda train"),
    session: Path | None = typer.Argument(None, help="a session folder: one prediction per window"),
    live: bool = typer.Option(False, "--live", help="run on the live target-sensor stream (the radar-only robot)"),
    rig: Path | None = typer.Option(None, "--rig", help="--live: the rig TOML"),
    simulate: bool = typer.Option(False, "--simulate", help="--live: the simulated rig"),
    label: str | None = typer.Option(None, "--label", help="--live --simulate: the surface the simulated robot drives over"),
    duration: float = typer.Option(30.0, "--duration", help="--live: seconds to run"),
    rrd: Path | None = typer.Option(None, "--rrd", help="--live: also log frames and predictions to this Rerun file"),
) -> None:
    """Predict with a trained run: each window of a session folder, or live."""
    if live:
        from saeda_model.live import run_live

        if (rig is None) == (not simulate):
            raise ConfigError("--live needs exactly one of --rig RIG.toml or --simulate")
        if simulate and not label:
            raise ConfigError("--live --simulate needs --label: the surface the simulated robot drives over")
        for p in run_live(run, rig=rig, simulate_label=label, duration_s=duration, rrd=rrd):
            typer.echo(f"{p.start_s:7.1f}-{p.end_s:6.1f} s  {p.prediction}")
        return
    if session is None:
        raise ConfigError("give a SESSION folder, or --live")
    from saeda_model.evaluate import predict_session

    table = predict_session(run, session)
    for row in table.itertuples():
        flag = "  (low quality)" if row.low_quality else ""
        typer.echo(f"window {row.window:3d}  {row.start_s:7.1f}-{row.end_s:6.1f} s  {row.prediction}{flag}")


def sweep_command(
    dataset: str = typer.Argument(..., help="dataset version PATH@1.0.0"),
    out: Path = typer.Option(..., "--out", help="folder for the table (JSON, CSV) and the curve picture"),
    methods: str = typer.Option(
        "saeda,distill,target-only,coral,dann,vada,ape", "--methods", help=f"comma-separated methods, of {METHOD_NAMES}"
    ),
    budgets: str = typer.Option("1,2,5,10,20", "--budgets", help="labelled target windows per class, comma-separated (0: every label)"),
    seeds: int = typer.Option(5, "--seeds", help="seeds per cell (mean and std over them)"),
    directions: str = typer.Option("lidar->radar,radar->lidar", "--directions", help="source->target pairs"),
    columns: bool = typer.Option(True, "--columns/--no-columns", help="also the paper's five columns (alone, transfer, fusion)"),
    epochs: int | None = EPOCHS,
    view: str = VIEW,
    size: str | None = SIZE,
    param: list[str] = typer.Option(
        [], "--param", help="a method's setting METHOD.KEY=VALUE (VALUE as JSON), repeatable, e.g. saeda.lr=1e-3"
    ),
    protocol: str = PROTOCOL,
    hide_sessions: int = HIDE,
    cache: Path | None = CACHE,
    scheduler: str | None = typer.Option(
        None, "--scheduler", help="run the fits on this dask.distributed cluster, tcp://HOST:PORT (its workers must see the dataset)"
    ),
    workers: int | None = typer.Option(
        None, "--workers", help="run the fits on N local worker processes (one thread each), started and stopped here"
    ),
    resume: bool = typer.Option(
        False,
        "--resume",
        help="--out holds an unfinished sweep of the same grid: fit only the cells missing from its cells.csv (and the failed ones)",
    ),
) -> None:
    """The label-budget question: every method x budget x seed x direction, as a table and a curve."""
    from rich.console import Console

    from saeda_model.options import parse_method_params, view_spec
    from saeda_model.run_config import method_class
    from saeda_model.sweep import SweepGrid, run_sweep

    grid = SweepGrid.parse(
        dataset,
        methods,
        budgets,
        seeds,
        directions,
        columns=columns,
        epochs=epochs,
        view=view_spec(view, size),
        params=parse_method_params(param),
        protocol=protocol,
        hidden_sessions=hide_sessions,
    )
    fit_cells = None
    if scheduler is not None or workers is not None:
        from saeda_model.cluster import cluster_fits

        fit_cells = cluster_fits(scheduler, workers)
    on_line = None if Console(stderr=True).is_terminal else lambda line: typer.echo(line, err=True)  # a log where no bar shows
    with progress_bars() as progress:
        result = run_sweep(grid, out, progress=progress, cache=cache, fit_cells=fit_cells, resume=resume, on_line=on_line)
    print_tables(Console(), result.table, result.columns, result.metric)  # after the bars, which were on stderr
    if any(method_class(m).trains_on_source_only for m in grid.methods):
        from saeda_model.diagnostics import source_only_note

        problem = "regression" if result.metric == "R^2" else "classification"
        for source, target in grid.directions:
            typer.echo(f"note: {source_only_note(source, target, problem)}", err=True)
    if "status" in result.cells:
        failed = result.cells[result.cells["status"] == "failed"]
        for row in failed.itertuples():
            typer.echo(f"failed: {row.direction} {row.method} k={row.budget} seed {row.seed}: {row.error}", err=True)
        typer.echo(
            f"{len(failed)} of {len(result.cells)} fits failed (rows with status 'failed' in {out / 'cells.csv'}); --resume fits them again",
            err=True,
        )
        raise typer.Exit(1)


def print_tables(console: Any, table: Any, columns: Any, metric: str) -> None:
    """The budget table (mean ± std over seeds) and the five columns (None: not run), with rich."""
    from rich.table import Table

    from saeda_model.sweep import mean_std

    budgets = table[table["direction"].str.contains("->")]
    t = Table(title=f"{metric}: mean ± std over seeds, by labelled target windows per class")
    sizes = sorted(budgets["budget"].unique())
    for name in ("direction", "method", *map(str, sizes)):
        t.add_column(name)
    for (direction, method), group in budgets.groupby(["direction", "method"], sort=True):
        cells = {int(r["budget"]): mean_std(r) for _, r in group.iterrows()}
        t.add_row(direction, method, *(cells.get(int(b), "") for b in sizes))
    console.print(t)
    if columns is not None:
        c = Table(title=f"{metric}: the paper's five columns")
        for name in columns.columns:
            c.add_column(name)
        for row in columns.itertuples(index=False):
            c.add_row(*map(str, row))
        console.print(c)
