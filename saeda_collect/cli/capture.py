"""`saeda capture`: record one session from the rig (or the simulated rig)."""

from __future__ import annotations

import sys
from pathlib import Path

import typer
from rich.console import Console

from saeda_collect.errors import ConfigError, DiskError


def capture(
    task: str = typer.Option(..., "--task", help="floor | sandpaper | activity"),
    label: str | None = typer.Option(None, "--label", help="the surface, grit or activity being recorded (with --simulate also the surface rendered)"),
    unlabelled: bool = typer.Option(False, "--unlabelled", help="store no label (instead of --label; with --simulate, --label still names the surface rendered)"),
    duration: float = typer.Option(..., "--duration", help="seconds to record (Ctrl-C stops early)"),
    out: Path = typer.Option(..., "--out", help="folder that receives the new session folder"),
    rig: Path | None = typer.Option(None, "--rig", help="rig TOML file"),
    simulate: bool = typer.Option(False, "--simulate", help="use the embedded simulated rig"),
    operator: str | None = typer.Option(None, "--operator", help="who records (default: login name)"),
    note: str = typer.Option("", "--note", help="free text kept with the session"),
    seed: int | None = typer.Option(None, "--seed", help="simulator seed (with --simulate; default: a fresh one per capture, kept in the session)"),
    quiet: bool = typer.Option(False, "--quiet", help="no live display, print only the session path"),
) -> None:
    """Record DURATION seconds into one new session folder under OUT, under --label or --unlabelled."""
    from saeda_collect.capture.display import LiveDisplay, summary_table
    from saeda_collect.capture.run import record, simulated_capture_rig
    from saeda_collect.config import load_rig

    if (rig is None) == (not simulate):
        raise ConfigError("give exactly one of --rig RIG.toml or --simulate")
    session_label = _session_label(label, unlabelled, simulate)
    config = simulated_capture_rig(task, label, seed=seed) if simulate else load_rig(rig)
    console = Console()
    args = dict(task=task, label=session_label, duration_s=duration, operator=operator, note=note)
    if quiet or not sys.stdout.isatty():
        result = record(config, out, **args)
    else:
        with LiveDisplay(console) as display:
            result = record(config, out, **args, on_update=display.update)
    if not quiet:
        console.print(summary_table(result))
    typer.echo(result.path)
    if result.stop_reason in ("disk_full", "write_error"):
        frames = ", ".join(f"{n} {s['frames']}" for n, s in result.stats.items())
        raise DiskError(f"{result.stop_reason} after {result.elapsed_s:.1f} s; session {result.path} kept with frames {frames} (status complete)")


def _session_label(label: str | None, unlabelled: bool, simulate: bool) -> str | None:
    """The label the session stores (None: --unlabelled); with --simulate, --label is also the surface rendered."""
    if simulate and label is None:
        raise ConfigError("--simulate needs --label SURFACE, the surface the simulator renders (add --unlabelled to store no label)")
    if not simulate and (label is None) == (not unlabelled):
        raise ConfigError("give exactly one of --label LABEL or --unlabelled")
    return None if unlabelled else label


def register(app: typer.Typer) -> None:
    """Add `saeda capture` to the root app."""
    app.command("capture")(capture)
