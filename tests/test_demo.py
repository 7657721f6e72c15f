"""saeda demo end to end on short simulated sessions (capture, dataset, review, training)."""

from __future__ import annotations

import json

import pytest

from typer.testing import CliRunner

from saeda_collect.cli.main import app
from saeda_collect.dataset import open_version
from saeda_collect.tasks import FLOOR

runner = CliRunner()


@pytest.mark.train
@pytest.mark.slow
def test_demo_runs_the_whole_loop(tmp_path):
    out = tmp_path / "demo"
    args = ["demo", "--out", str(out), "--seconds", "20", "--methods", "saeda,distill,target-only", "--epochs", "2", "--size", "8x8"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert len(list((out / "sessions").iterdir())) == len(FLOOR.labels)
    version = open_version(f"{out / 'floor-ds'}@1.0.0")
    assert version.version == "1.0.0" and set(version.window_table()["label"]) == set(FLOOR.labels)
    assert (out / "review.rrd").stat().st_size > 0
    for method in ("saeda", "distill", "target-only"):
        metrics = json.loads((out / "runs" / method / "metrics.json").read_text())
        assert metrics["labels"] and 0.0 <= metrics["accuracy"] <= 1.0
        assert (out / "runs" / method / "model.pt").is_file()
    lines = result.output.splitlines()  # not a terminal: paths and commands must still come whole, one per line
    assert any(f"(rerun {out / 'review.rrd'})" in line for line in lines)
    assert any(f"saeda predict {out / 'runs' / 'saeda'} --live --simulate" in line for line in lines)
    again = runner.invoke(app, ["demo", "--out", str(out)])  # a second demo never mixes with (or deletes) the first
    assert again.exit_code == 2 and "already holds files" in again.output
    text = " ".join(result.output.split())
    assert "simulated data" in text.lower() and "target-only" in text and str(out / "review.rrd") in text
