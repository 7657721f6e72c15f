"""`saeda capture`: record one session from the rig (or the simulated rig)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

import typer
from rich.console import Console

from saeda_collect.errors import ConfigError, DiskError

if TYPE_CHECKING:
    from saeda_collect.config import RigConfig
    from saeda_collect.simulation.route import Leg


def capture(
    task: str = typer.Option(..., "--task", help="floor | sandpaper | activity"),
    label: str | None = typer.Option(
        None, "--label", help="the surface, grit or activity being recorded (with --simulate also the surface rendered)"
    ),
    unlabelled: bool = typer.Option(
        False, "--unlabelled", help="store no label (instead of --label; with --simulate, --label still names the surface rendered)"
    ),
    duration: float | None = typer.Option(None, "--duration", help="seconds to record (Ctrl-C stops early); with --route, the route's"),
    out: Path = typer.Option(..., "--out", help="folder that receives the new session folder"),
    rig: Path | None = typer.Option(None, "--rig", help="rig TOML file"),
    simulate: bool = typer.Option(False, "--simulate", help="use the embedded simulated rig"),
    operator: str | None = typer.Option(None, "--operator", help="who records (default: login name)"),
    note: str = typer.Option("", "--note", help="free text kept with the session"),
    seed: int | None = typer.Option(
        None, "--seed", help="simulator seed (with --simulate; default: a fresh one per capture, kept in the session)"
    ),
    route: str | None = typer.Option(
        None,
        "--route",
        help='with --simulate: surfaces crossed in turn, "tiles:40,thin_carpet:60" (seconds each); the session is unlabelled',
    ),
    fast: bool = typer.Option(
        False, "--fast", help="with --simulate: render at simulated time, as fast as the simulator can (no live display)"
    ),
    quiet: bool = typer.Option(False, "--quiet", help="no live display, print only the session path"),
) -> None:
    """Record DURATION seconds into one new session folder under OUT, under --label or --unlabelled (or a simulated --route)."""
    from saeda_collect.capture.display import LiveDisplay, summary_table
    from saeda_collect.capture.run import record, simulated_capture_rig

    if (rig is None) == (not simulate):
        raise ConfigError("give exactly one of --rig RIG.toml or --simulate")
    if not simulate and (route is not None or fast):
        raise ConfigError("--route and --fast drive the simulator: add --simulate")
    legs = _route(route, label, task)
    session_label = None if legs else _session_label(label, unlabelled, simulate)
    duration = _duration(duration, legs)
    config = simulated_capture_rig(task, None if legs else label, seed=seed, route=legs) if simulate else _load_rig(rig)
    console = Console()
    args = dict(task=task, label=session_label, duration_s=duration, operator=operator, note=note)
    if fast:
        from saeda_collect.capture.simulated import record_simulated

        result = record_simulated(config, out, **args)
    elif quiet or not sys.stdout.isatty():
        result = record(config, out, **args)
    else:
        with LiveDisplay(console) as display:
            result = record(config, out, **args, on_update=display.update)
    if not quiet:
        console.print(summary_table(result))
    typer.echo(result.path)
    if result.stop_reason in ("disk_full", "write_error"):
        frames = ", ".join(f"{n} {s.frames}" for n, s in result.stats.items())
        raise DiskError(
            f"{result.stop_reason} after {result.elapsed_s:.1f} s; session {result.path} kept with frames {frames} (status complete)"
        )


def _load_rig(path: Path | None) -> RigConfig:
    from saeda_collect.config import load_rig

    return load_rig(path)


def _route(route: str | None, label: str | None, task: str) -> tuple[Leg, ...] | None:
    """The legs of --route (None without one); a route session has no label."""
    if route is None:
        return None
    if label is not None:
        raise ConfigError("--route renders its own surfaces and stores no label: drop --label")
    from saeda_collect.simulation.route import parse_route

    return parse_route(route, task)


def _duration(duration: float | None, legs: tuple[Leg, ...] | None) -> float:
    """--duration, or the route's length; a route and another duration disagree."""
    if legs is None:
        if duration is None:
            raise ConfigError("--duration SECONDS is required (or give --route)")
        return duration
    from saeda_collect.simulation.route import route_seconds

    total = route_seconds(legs)
    if duration is not None and abs(duration - total) > 1e-9:
        raise ConfigError(f"--duration {duration:g} but the route lasts {total:g} s: drop --duration")
    return total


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
