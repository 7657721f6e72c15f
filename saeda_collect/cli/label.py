"""`saeda label set|import|show`: label windows by id or time range, with history.

TARGET is a session folder or a dataset repository (its branch; "PATH@TAG" is
refused: released tags are never rewritten). Every command validates all it is
given before writing anything.
"""

from __future__ import annotations

import getpass
import json
from typing import Any

import typer

from saeda_collect.cli.common import make_app
from saeda_collect.errors import LabelError
from saeda_collect.labels import LabelChange, LabelRequest, LabelTarget, read_label_csv, set_labels
from saeda_collect.tasks import label_text

app = make_app("label windows of a session or dataset (by window id or time range), with history")

ANNOTATOR = typer.Option(None, "--annotator", help="who labels (default: the OS user)")


def default_annotator() -> str:
    try:
        return getpass.getuser()
    except (KeyError, OSError):  # no login name in some containers
        return "unknown"


@app.command("set")
def set_command(
    target: str = typer.Argument(..., help="session folder or dataset repository"),
    label: str = typer.Option(..., "--label", help="the new label (a class of the session's task)"),
    window: list[int] | None = typer.Option(None, "--window", help="window id (repeatable)"),
    start_s: float | None = typer.Option(None, "--from", help="range start, seconds from session start"),
    end_s: float | None = typer.Option(None, "--to", help="range end; labels every window wholly inside"),
    session: str | None = typer.Option(None, "--session", help="session id (needed where TARGET holds several)"),
    annotator: str | None = ANNOTATOR,
    note: str = typer.Option("", "--note", help="why, kept in the history"),
) -> None:
    """Label windows by id (--window) or by a time range (--from S --to S)."""
    if window and (start_s is not None or end_s is not None):
        raise LabelError("give --window or --from/--to, not both")
    if not window and (start_s is None or end_s is None):
        raise LabelError("give --window ID, or both --from S and --to S")
    common = {"label": label, "session_id": session, "note": note}
    ids: list[int | None] = list(window) if window else [None]
    requests = [LabelRequest(window=w, start_s=start_s, end_s=end_s, **common) for w in ids]
    _label(_open(target), requests, annotator)


@app.command("import")
def import_command(
    file: str = typer.Argument(..., help="CSV file: label, window or start_s+end_s, optional session_id, note, annotator"),
    target: str = typer.Option(..., "--target", help="session folder or dataset repository"),
    annotator: str | None = ANNOTATOR,
) -> None:
    """Apply a label CSV file: every row is checked first, and nothing is written unless all are valid."""
    requests = read_label_csv(file)
    _label(_open(target), requests, annotator, message=f"import {file}")


def _open(target: str, *, read_only: bool = False) -> LabelTarget:
    from saeda_collect.dataset.labels import open_label_target  # icechunk: only where a label command runs

    return open_label_target(target, read_only=read_only)


def _label(target: LabelTarget, requests: list[LabelRequest], annotator: str | None, message: str = "") -> None:
    changes = set_labels(target, requests, annotator or default_annotator(), message)
    if not changes:
        typer.echo("nothing changed: the windows already have these labels")
        return
    dropped = _dropped(target)
    for change in (c for per_session in changes.values() for c in per_session):
        mark = " (dropped at a block boundary: in no split, so no run sees it)" if (change.session_id, change.window) in dropped else ""
        typer.echo(f"{change.session_id} window {change.window}: {label_text(change.old)} -> {label_text(change.new)}{mark}")
    typer.echo(f"{sum(len(c) for c in changes.values())} window(s) relabelled")


def _dropped(target: LabelTarget) -> set[tuple[str, int]]:
    """The (session, window) pairs a dataset target drops at block boundaries (none for a session folder)."""
    from saeda_collect.dataset import open_version
    from saeda_collect.dataset.dropped import dropped_windows
    from saeda_collect.dataset.labels import DatasetLabels

    return set(dropped_windows(open_version(str(target.path))).dropped) if isinstance(target, DatasetLabels) else set()


@app.command("show")
def show_command(
    target: str = typer.Argument(..., help="session folder, dataset repository, released version PATH@TAG, or pack"),
    as_json: bool = typer.Option(False, "--json", help="print JSON"),
    history: bool = typer.Option(False, "--history", help="also list every change: when, who, old, new, note"),
) -> None:
    """The current label of every window, and (--history) every change made."""
    opened = _open(target, read_only=True)
    docs = [_session_doc(opened, sid) for sid in opened.session_ids()]
    if as_json:
        typer.echo(json.dumps({"task": opened.task.name, "sessions": docs}, indent=2))
        return
    for doc in docs:
        _print_session(doc, history)


def _session_doc(target: LabelTarget, session_id: str) -> dict[str, Any]:
    state = target.state(session_id)
    windows = [
        {
            "id": w.id,
            "start_s": w.start_s,
            "end_s": w.end_s,
            "label": state.label(w.id),
            "changed": w.id in state.overrides,
            "low_quality": w.low_quality,
        }
        for w in target.windows(session_id)
    ]
    history = [_change_doc(c) for c in state.history]
    return {
        "session_id": session_id,
        "default": state.default,
        "window_params": state.window_params.to_dict(),
        "windows": windows,
        "history": history,
    }


def _change_doc(change: LabelChange) -> dict[str, Any]:
    return {k: getattr(change, k) for k in ("at", "annotator", "window", "old", "new", "note", "source")}


def _print_session(doc: dict[str, Any], history: bool) -> None:
    changed = sum(w["changed"] for w in doc["windows"])
    typer.echo(f"{doc['session_id']}: captured as {label_text(doc['default'])}, {len(doc['windows'])} windows, {changed} relabelled")
    for w in doc["windows"]:
        marks = ("*" if w["changed"] else " ") + ("!" if w["low_quality"] else " ")
        typer.echo(f"  {w['id']:>4} {w['start_s']:>9.3f} {w['end_s']:>9.3f} {marks} {label_text(w['label'])}")
    if history:
        typer.echo(f"  history ({len(doc['history'])} change{'' if len(doc['history']) == 1 else 's'}):")
        for c in doc["history"]:
            note = f"  ({c['note']})" if c["note"] else ""
            typer.echo(
                f"    {c['at']}  {c['annotator']}  window {c['window']}: {label_text(c['old'])} -> {label_text(c['new'])}  [{c['source']}]{note}"
            )
    typer.echo("  (* relabelled, ! low quality: left out of training by default)")
