"""`saeda review TARGET`: show a session's paired frames, windows and labels in Rerun.

The viewer cannot write labels back: read a window id (or a time range) off
the viewer, run `saeda label set TARGET --window ID --label CLASS`, and review
again to see the new label and its history.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import typer

from saeda_collect.cli.common import progress_bars
from saeda_collect.errors import ConfigError
from saeda_collect.outputs import refuse_existing


def register(app: typer.Typer) -> None:
    """Add the top-level `review` command to the root app."""
    app.command("review")(review_command)


def review_command(
    target: str = typer.Argument(..., help="a session folder, a dataset version PATH@1.0.0, or a pack X.zarr.zip"),
    window: int | None = typer.Option(None, "--window", help="start the view at this window id (its span is selected)"),
    out: Path | None = typer.Option(None, "--out", help="write a .rrd file (default: <session id>.rrd here)"),
    spawn: bool = typer.Option(False, "--spawn", help="open the native Rerun viewer instead of writing a file"),
    session_id: str | None = typer.Option(None, "--session", help="dataset targets: the session to show"),
    label: str | None = typer.Option(None, "--label", help="dataset targets: show the first session holding this class"),
    slop_ms: float | None = typer.Option(None, "--slop-ms", help="pairing slop in ms (default: half a lidar period)"),
    port: int = typer.Option(9876, "--port", help="--spawn: the viewer's gRPC port"),
    force: bool = typer.Option(False, "--force", help="replace the .rrd file if it exists"),
    suggest: bool = typer.Option(False, "--suggest", help="add the suggested segments (`saeda label suggest`) as a lane"),
    run: str | None = typer.Option(None, "--run", help="with --suggest: label the segments with this trained run"),
) -> None:
    """Write (or spawn) a Rerun recording: radar | lidar side by side on one timeline, window lanes, capture stats.

    Read a window id (or a time range) off the viewer, label it with
    `saeda label set TARGET --window ID --label CLASS`, then review again.
    """
    from saeda_collect.review import open_review, spawn_review, write_review

    if spawn and out is not None:
        raise ConfigError("give either --out FILE.rrd or --spawn, not both")
    if slop_ms is not None and slop_ms < 0:
        raise ConfigError(f"--slop-ms {slop_ms} must be >= 0")
    item = open_review(target, session_id=session_id, label=label)
    out = out or Path(f"{item.session.session_id}.rrd")
    if not spawn:
        refuse_existing(out, force)  # before the recording is made
    if run is not None and not suggest:
        raise ConfigError("--run labels the suggested segments: give --suggest too")
    slop_s = None if slop_ms is None else slop_ms / 1e3
    _print_listing(item.session.session_id, item.others)
    suggestions = _suggestions(item, run) if suggest else None
    if spawn:
        with progress_bars() as progress:
            spawn_review(item, window=window, slop_s=slop_s, port=port, progress=progress, suggestions=suggestions)
        typer.echo(f"streamed {item.session.session_id} into the Rerun viewer")
        return
    began = time.perf_counter()
    with progress_bars(enabled=sys.stdout.isatty()) as progress:
        path = write_review(item, out, window=window, slop_s=slop_s, progress=progress, suggestions=suggestions)
    counts = ", ".join(f"{item.session.n_frames(s)} {s}" for s in item.session.sensors)
    typer.echo(
        f"wrote {path} ({counts} frames, {len(item.windows)} windows) in {time.perf_counter() - began:.1f} s; open it with: rerun {path}"
    )


def _suggestions(item: Any, run: str | None) -> Any:
    from saeda_collect.suggestions.plugins import suggestions

    return suggestions(item.session, item.windows, run=run)


def _print_listing(shown: str, others: list[str]) -> None:
    if others:
        typer.echo(f"showing {shown}; other sessions (pick with --session ID):")
        for other in others:
            typer.echo(f"  {other}")
