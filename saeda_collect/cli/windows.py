"""`saeda session windows PATH`: the windows of a session, their quality and current label."""

from __future__ import annotations

import json
from dataclasses import replace
from typing import Any

import typer

from saeda_collect.labels import load_session_labels
from saeda_collect.session.reader import Session
from saeda_collect.session.verify import open_checked
from saeda_collect.tasks import label_text
from saeda_collect.windows import Window, WindowParams, compute_windows

UNKNOWN_LABEL = "?"


def register(session_app: typer.Typer) -> None:
    """Add the `windows` command to the `session` group."""
    session_app.command("windows")(windows_command)


def windows_command(
    path: str = typer.Argument(..., help="session folder"),
    as_json: bool = typer.Option(False, "--json", help="print JSON instead of a table"),
    length: float | None = typer.Option(None, "--length", help="window length in seconds (default: the labels' windowing, 5)"),
    stride: float | None = typer.Option(None, "--stride", help="stride in seconds (default: the labels' windowing, 3)"),
    min_coverage: float | None = typer.Option(None, "--min-coverage", help="coverage below this marks a window low quality (default 0.9)"),
) -> None:
    """List id, start/end seconds from session start, coverage per sensor, quality and label."""
    session = open_checked(path)
    state = load_session_labels(session)
    params = _params(state.window_params, length, stride, min_coverage)
    windows = compute_windows(session, params)
    labels = state.labels_under(params, windows) or [UNKNOWN_LABEL] * len(windows)
    if as_json:
        typer.echo(json.dumps(_document(session, params, windows, labels), indent=2))
        return
    _print_table(session, params, windows, labels)
    if UNKNOWN_LABEL in labels:
        p = state.window_params
        typer.echo(
            f"labels ('{UNKNOWN_LABEL}') are kept per window of the {p.length_s} s / {p.stride_s} s windowing; "
            "leave out --length/--stride to see them"
        )


def _params(stored: WindowParams, length: float | None, stride: float | None, min_coverage: float | None) -> WindowParams:
    given = {"length_s": length, "stride_s": stride, "min_coverage": min_coverage}
    return replace(stored, **{k: v for k, v in given.items() if v is not None})


def _document(session: Session, params: WindowParams, windows: list[Window], labels: list[str | None]) -> dict[str, Any]:
    rows = [{**w.to_dict(), "label": label} for w, label in zip(windows, labels, strict=True)]
    return {"session_id": session.session_id, "window_params": params.to_dict(), "windows": rows}


def _print_table(session: Session, params: WindowParams, windows: list[Window], labels: list[str | None]) -> None:
    sensors = session.sensors
    typer.echo(f"{session.session_id}: {len(windows)} windows of {params.length_s} s every {params.stride_s} s")
    header = ["id", "start_s", "end_s", *[f"{s}_cov" for s in sensors], "label", "quality"]
    typer.echo("  ".join(f"{h:>9}" for h in header[:-1]) + "  quality")
    for w, label in zip(windows, labels, strict=True):
        quality = "low: " + "; ".join(w.reasons) if w.low_quality else "ok"
        cells = [w.id, f"{w.start_s:.3f}", f"{w.end_s:.3f}", *[f"{w.spans[s].coverage:.2f}" for s in sensors], label_text(label)]
        typer.echo("  ".join(f"{c:>9}" for c in cells) + f"  {quality}")
