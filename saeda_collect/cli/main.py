"""The `saeda` command: one typer app per command group, mounted here.

Command bodies live in the group modules and only call library functions;
heavy imports (torch, rerun) happen inside the commands that need them.
"""

from __future__ import annotations

import os
import sys

from saeda_collect.cli import capture, common, dataset, demo, devices, label, label_here, model, review, session, windows
from saeda_collect.cli.common import make_app

app = make_app("saeda: capture lidar + radar sessions, curate datasets, review in Rerun, train SAEDA.")
devices.register(app)
capture.register(app)
windows.register(session.app)
app.add_typer(session.app, name="session")
label_here.register(label.app)
app.add_typer(label.app, name="label")
app.add_typer(dataset.app, name="dataset")
review.register(app)
model.register(app)
demo.register(app)


def main() -> None:
    """The `saeda` console script."""
    try:
        app()
    except SystemExit:
        if common.storage_failed:
            # Icechunk requests still in flight would panic (a Rust backtrace) once Python
            # finalises: leave at once, the one-line error already said what failed.
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(common.EXIT_ERROR)
        raise
