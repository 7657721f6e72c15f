"""`saeda annotate TARGET`: label windows in Rerun, beside a label pad in the terminal (or a
page on 127.0.0.1 with --web): drag a time range in the viewer, press a class key."""

from __future__ import annotations

import os
from typing import Any

import typer

from saeda_collect.cli.label import ANNOTATOR, default_annotator

QUIET_SDK = "warn,re_grpc_client=off,re_sdk=off"


def annotate(
    target: str = typer.Argument(..., help="session folder, or dataset repository (folder or s3://; its main branch)"),
    session: str | None = typer.Option(None, "--session", help="session id (needed where TARGET holds several)"),
    viewer: str | None = typer.Option(None, "--viewer", help="URL of a running Rerun viewer (default: spawn one)"),
    annotator: str | None = ANNOTATOR,
    web: bool = typer.Option(False, "--web", help="serve the pad as a page on 127.0.0.1 instead of the terminal"),
    port: int = typer.Option(0, "--port", help="with --web: the page's port (0: a free one)"),
    run: str | None = typer.Option(
        None, "--run", help="a trained run folder: label the suggested segments with it (s spreads their label)"
    ),
) -> None:
    """Label a session in a Rerun viewer: keys 1-9 label the windows inside the dragged range
    (or under the cursor), s spreads, n / p go to the next / previous window needing attention, u undoes, q quits."""
    # A viewer that goes away is the pad's own one status line, not the SDK's log lines
    # (read when rerun is first imported, just below).
    os.environ.setdefault("RUST_LOG", QUIET_SDK)
    from saeda_collect.annotate.pad import run_pad
    from saeda_collect.annotate.start import start_annotation
    from saeda_collect.suggestions.plugins import suggestions

    def suggest(item: Any) -> Any:  # at start, from the session's frames; a run, where given, labels the segments
        return suggestions(item.session, item.windows, run=run)

    annotation, link = start_annotation(
        target, session_id=session, viewer_url=viewer, annotator=annotator or default_annotator(), suggest=suggest
    )
    try:
        if web:
            from saeda_collect.annotate.web import serve_pad

            serve_pad(annotation, port=port)
        else:
            run_pad(annotation)
    finally:
        link.close()


def register(app: typer.Typer) -> None:
    """Add `saeda annotate` to the root app."""
    app.command("annotate")(annotate)
