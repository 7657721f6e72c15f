"""`saeda session ...`: placeholder until its issue lands."""

from saeda_collect.cli.common import make_app

app = make_app("session commands")
