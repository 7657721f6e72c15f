"""`saeda label here TARGET --label X`: label the window under the Rerun viewer's time cursor.

Scrub the viewer that `saeda review TARGET --spawn` opened to a window, then
run this: it reads the viewer's cursor, finds the window under it and labels
it through the same labelling API as `saeda label set`, history kept.
"""

from __future__ import annotations

import typer

from saeda_collect.cli.label import ANNOTATOR, default_annotator
from saeda_collect.tasks import label_text


def register(app: typer.Typer) -> None:
    """Add `here` to the `label` group."""
    app.command("here")(here_command)


def here_command(
    target: str = typer.Argument(..., help="the session folder or dataset repository you reviewed"),
    label: str = typer.Option(..., "--label", help="the new label (a class of the session's task)"),
    viewer: str | None = typer.Option(
        None, "--viewer", help="the viewer's URL (default: rerun+http://127.0.0.1:9876/proxy, where `saeda review --spawn` listens)"
    ),
    session: str | None = typer.Option(None, "--session", help="session id, where the viewer's recording does not name one"),
    annotator: str | None = ANNOTATOR,
    note: str = typer.Option("", "--note", help="why, kept in the history"),
) -> None:
    """Label the window under the viewer's time cursor (on the session_time timeline)."""
    from saeda_collect.dataset.labels import open_label_target
    from saeda_collect.review.cursor import DEFAULT_VIEWER_URL, label_under_cursor, read_cursor, read_viewer_state

    url = viewer or DEFAULT_VIEWER_URL
    opened = open_label_target(target)  # a bad TARGET is named before the viewer is asked
    cursor = read_cursor(read_viewer_state(url), url)
    done = label_under_cursor(opened, cursor, label, annotator or default_annotator(), session_id=session, note=note, target_name=target)
    where = (
        f"{done.session_id} window {done.window.id} ({done.window.start_s:.3f} .. {done.window.end_s:.3f} s, cursor at {done.t_s:.3f} s)"
    )
    if done.change is None:
        typer.echo(f"{where}: already {label}, nothing changed")
    else:
        typer.echo(f"{where}: {label_text(done.change.old)} -> {label_text(done.change.new)}")
