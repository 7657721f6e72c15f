"""The `saeda` command: one typer app per command group, mounted here.

Command bodies live in the group modules and only call library functions;
heavy imports (torch, rerun) happen inside the commands that need them. Other
packages add commands through the `saeda.commands` entry point group (the trainer's:
saeda_model.cli), so this side never imports them.
"""

from __future__ import annotations

import os
import sys
from importlib.metadata import entry_points

from saeda_collect.cli import annotate, capture, common, dataset, devices, label, label_here, label_suggest, review, session, windows
from saeda_collect.cli.common import make_app

COMMAND_PLUGINS = "saeda.commands"  # entry points: register(app) functions

app = make_app("saeda: capture lidar + radar sessions, curate datasets, review in Rerun, train SAEDA.")
devices.register(app)
capture.register(app)
windows.register(session.app)
app.add_typer(session.app, name="session")
label_here.register(label.app)
label_suggest.register(label.app)
app.add_typer(label.app, name="label")
app.add_typer(dataset.app, name="dataset")
review.register(app)
annotate.register(app)
for plugin in entry_points(group=COMMAND_PLUGINS):
    plugin.load()(app)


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
    finally:
        if "zarr" in sys.modules:  # a command that never read a store leaves nothing to close
            from saeda_collect.zarr_private import cancel_pending_tasks

            cancel_pending_tasks()
