"""`saeda label suggest TARGET`: where the surface changes in each session, and what to check first.

Change points come from the session's own frames (no model); `--run RUN` labels each
segment with a trained run's majority prediction and mean confidence; `--budget K` lists
the K windows to label first (the trainer's label-budget selection).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import Any

import typer

from saeda_collect.cli.common import progress_bars
from saeda_collect.errors import ConfigError, DatasetError, SessionError
from saeda_collect.suggestions import Suggestions

NONE = "-"


def register(app: typer.Typer) -> None:
    """Add `suggest` to the `label` group."""
    app.command("suggest")(suggest_command)


def suggest_command(
    target: str = typer.Argument(..., help="session folder, or dataset (folder, s3://, PATH@TAG, pack)"),
    session: str | None = typer.Option(None, "--session", help="only this session of a dataset"),
    run: str | None = typer.Option(None, "--run", help="a trained run folder: label each segment with its predictions"),
    budget: int | None = typer.Option(None, "--budget", help="list the K windows to label first (the trainer's selection)"),
    as_json: bool = typer.Option(False, "--json", help="print JSON"),
) -> None:
    """Suggest segments between changes of surface per session, and the windows to check first."""
    if budget is not None:
        _budget(target, session, budget, run, as_json)
        return
    from saeda_collect.suggestions.plugins import suggestions

    with progress_bars() as progress:
        found = []
        for item, advance in _items(target, session, progress):
            found.append((suggestions(item.session, item.windows, run=run), item.windows))
            advance(1)
    if as_json:
        typer.echo(json.dumps({"sessions": [suggestion_doc(s, w) for s, w in found]}, indent=2))
        return
    for s, windows in found:
        typer.echo("\n".join(suggestion_lines(s, windows)))


def _items(target: str, session_id: str | None, progress: Any) -> Iterator[tuple[Any, Any]]:
    """Each session of TARGET (or the one --session names) opened for review, with a progress step."""
    from saeda_collect.addresses import SESSION, resolve
    from saeda_collect.review.source import open_review

    if session_id is not None or resolve(target, error=SessionError).kind == SESSION:
        ids: list[str | None] = [session_id]
    else:
        from saeda_collect.dataset.reader import open_version  # icechunk: only for a dataset

        ids = list(open_version(target).sessions())
        if not ids:
            raise DatasetError(f"{target}: holds no sessions; add one with `saeda dataset add`")
    advance = progress.task("suggesting", len(ids))
    for sid in ids:
        yield open_review(target, session_id=sid), advance


def suggestion_doc(s: Suggestions, windows: list[Any]) -> dict[str, Any]:
    """JSON-ready: the segments, the change points and the windows to check, with why."""
    return {
        "session_id": s.session_id,
        "run": s.run,
        "segments": [{"start_s": g.start_s, "end_s": g.end_s, "label": g.label, "confidence": g.confidence} for g in s.segments],
        "change_points_s": list(s.change_points_s),
        "check": [
            {"window": i, "start_s": windows[i].start_s, "end_s": windows[i].end_s, "why": why}
            for i, why in zip(s.check_order, s.check_why, strict=True)
        ],
        "details": s.details,
    }


def suggestion_lines(s: Suggestions, windows: list[Any]) -> list[str]:
    """The text `label suggest` prints for one session."""
    by = f", labelled by the run {s.run}" if s.run else ""
    lines = [
        f"{s.session_id}: {len(s.segments)} segment(s), {len(s.change_points_s)} change point(s){by}",
        f"  {'segment':>7}  {'start s':>8}  {'end s':>8}  {'label':<18} confidence",
    ]
    for k, g in enumerate(s.segments, start=1):
        confidence = NONE if g.confidence is None else f"{g.confidence:.2f}"
        lines.append(f"  {k:>7}  {g.start_s:>8.2f}  {g.end_s:>8.2f}  {g.label or NONE:<18} {confidence}")
    checks = [f"w{i} ({windows[i].start_s:.1f}-{windows[i].end_s:.1f} s, {why})" for i, why in zip(s.check_order, s.check_why, strict=True)]
    lines.append("  check first: " + (", ".join(checks) if checks else "nothing (no change found)"))
    return lines


def _budget(target: str, session_id: str | None, budget: int, run: str | None, as_json: bool) -> None:
    from saeda_collect.suggestions.plugins import select_for_budget

    if budget < 1:
        raise ConfigError(f"--budget {budget}: give the number of windows to label first, 1 or more")
    if session_id is not None:
        raise ConfigError("--budget chooses among every session of TARGET: drop --session")
    rows = [_budget_row(row) for row in select_for_budget(target, budget, run=run, seed=0)]
    if as_json:
        typer.echo(json.dumps({"budget": budget, "windows": rows}, indent=2))
        return
    typer.echo(f"label these {len(rows)} window(s) first:")
    for row in rows:
        typer.echo(f"  {row['session_id']} w{row['window']}: {row['why']}")


def _budget_row(row: Any) -> dict[str, Any]:
    """A row of the budget selection, checked: it comes from another package."""
    if (
        not isinstance(row, dict)
        or not isinstance(row.get("session_id"), str)
        or isinstance(row.get("window"), bool)
        or not isinstance(row.get("window"), int)
    ):
        raise ConfigError(f"the label-budget selection returned {str(row)[:80]!r}, not a row with session_id, window and why")
    return {"session_id": row["session_id"], "window": row["window"], "why": str(row.get("why", ""))}
