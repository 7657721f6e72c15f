"""saeda demo end to end on short simulated sessions (capture, dataset, review, the rig
protocol's runs and the every-label ceiling), run small: 20 s sessions, 2 epochs, 8x8."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from saeda_collect.cli.main import app
from saeda_collect.dataset import open_version
from saeda_collect.tasks import FLOOR

runner = CliRunner()
RUNS = ("distill", "target-only", "ceiling")


@pytest.mark.train
@pytest.mark.slow
def test_demo_runs_the_whole_loop_on_held_out_sessions(tmp_path):
    out = tmp_path / "demo"
    args = [
        "demo",
        "--out",
        str(out),
        "--seconds",
        "20",
        "--unlabelled-sessions",
        "1",
        "--methods",
        "distill,target-only",
        "--epochs",
        "2",
        "--size",
        "8x8",
    ]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert len(list((out / "sessions").iterdir())) == 4 * len(FLOOR.labels)  # 3 labelled + 1 unlabelled per class
    first = open_version(f"{out / 'floor-ds'}@1.0.0").window_table(include_unlabelled=True)
    assert set(first["label"].dropna()) == set(FLOOR.labels) and (~first["labelled"]).sum() > 0
    by_split = first.groupby("split")["session_id"].apply(set)
    assert not by_split["test"] & (by_split["train"] | by_split["val"]) and not by_split["train"] & by_split["val"]  # whole sessions
    assert set(first.loc[~first["labelled"], "split"]) == {"train"}
    labelled_later = open_version(f"{out / 'floor-ds'}@1.1.0").window_table(include_unlabelled=True)
    assert labelled_later["labelled"].all() and labelled_later.set_index(["session_id", "window"])["split"].equals(
        first.set_index(["session_id", "window"])["split"]
    )
    assert (out / "review.rrd").stat().st_size > 0
    text = " ".join(result.output.split())
    for name in RUNS:
        metrics = json.loads((out / "runs" / name / "metrics.json").read_text())
        config = json.loads((out / "runs" / name / "config.json").read_text())
        assert metrics["labels"] and 0.0 <= metrics["accuracy"] <= 1.0 and metrics["test_sessions_in_training"] == []
        assert (out / "runs" / name / "model.pt").is_file()
        assert config["spec"]["protocol"] == ("paper" if name == "ceiling" else "rig") and config["spec"]["labelled_per_class"] is None
        assert all(f"{name}: {' '.join(w.split())}" in text for w in metrics["warnings"])  # the table prints each run's warnings
    assert json.loads((out / "runs" / "ceiling" / "config.json").read_text())["dataset"]["version"] == "1.1.0"
    lines = result.output.splitlines()  # not a terminal: paths and commands must still come whole, one per line
    assert any(f"(rerun {out / 'review.rrd'})" in line for line in lines)
    assert any(f"saeda predict {out / 'runs' / 'distill'} --live --simulate" in line for line in lines)
    again = runner.invoke(app, ["demo", "--out", str(out)])  # a second demo never mixes with (or deletes) the first
    assert again.exit_code == 2 and "already holds files" in again.output
    assert "simulated data" in text.lower() and "simulated time" in text and "held-out sessions" in text and "warnings" in text


@pytest.mark.train
@pytest.mark.slow
@pytest.mark.parametrize(("methods", "named"), [("nope", "'nope'"), ("distill,fusion", "fusion"), (",", "--methods")])
def test_a_bad_method_is_refused_before_anything_is_captured(tmp_path, methods, named):
    from cli_checks import refused

    refused(["demo", "--out", tmp_path / "demo", "--methods", methods], [named])
    assert not (tmp_path / "demo").exists()
