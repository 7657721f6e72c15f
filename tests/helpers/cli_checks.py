"""The one check every hostile-input and fault test makes of the CLI: a refusal is one line."""

from __future__ import annotations

from typing import Any

from typer.testing import CliRunner

from saeda_collect.cli.main import app

runner = CliRunner()


def refused(args: list[Any], names: list[str] = ()) -> str:
    """Run the CLI; it must exit 2 with one line, no traceback, naming every one of `names`."""
    result = runner.invoke(app, [str(a) for a in args])
    out = result.output
    assert isinstance(result.exception, SystemExit) and result.exit_code == 2, f"crashed or passed ({result.exception!r}):\n{out}"
    assert "Traceback" not in out and out.strip().count("\n") == 0, out
    for name in names:
        assert name in out, f"{name!r} not in {out!r}"
    return out
