"""The `saeda` command: one typer app per command group, mounted here.

Command bodies live in the group modules and only call library functions;
heavy imports (torch, rerun) happen inside the commands that need them.
"""

from __future__ import annotations

from saeda_collect.cli import capture, dataset, demo, devices, label, label_here, model, review, session, windows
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
