"""A score on test windows from sessions that also gave training windows is said so:
`train` and `evaluate` warn, and metrics.json records those sessions (issue 20, part 2)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from model_datasets import build_dataset
from typer.testing import CliRunner

from saeda_collect.cli.main import app

pytestmark = [pytest.mark.slow, pytest.mark.train]

runner = CliRunner()
FAST = ["--method", "target-only", "--epochs", "2", "--size", "4x4"]
SHARED = "test sessions also gave this run training windows (block splits"


@pytest.fixture(scope="module")
def versions(tmp_path_factory) -> dict[str, str]:
    """One session per class (time-block splits) and three per class (whole sessions)."""
    root = tmp_path_factory.mktemp("scenes")
    return {
        "blocks": f"{build_dataset(root / 'blocks', sessions_per_class=1, seconds=40.0)}@1.0.0",
        "sessions": f"{build_dataset(root / 'sessions', sessions_per_class=3)}@1.0.0",
    }


def train(dataset: str, out: Path):
    return runner.invoke(app, ["train", dataset, *FAST, "--out", str(out)])


def test_train_and_evaluate_on_block_splits_warn_and_record_the_sessions(versions, tmp_path) -> None:
    result = train(versions["blocks"], tmp_path / "run")
    assert result.exit_code == 0, result.output
    assert "warning: 3 of the 3 " + SHARED in result.stderr
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    config = json.loads((tmp_path / "run" / "config.json").read_text())
    assert len(metrics["test_sessions_in_training"]) == 3 and set(metrics["test_sessions_in_training"]) <= set(config["train_sessions"])
    assert any(SHARED in w for w in metrics["warnings"])
    scored = runner.invoke(app, ["evaluate", str(tmp_path / "run"), "--json"])
    assert scored.exit_code == 0, scored.output
    assert "warning: 3 of the 3 " + SHARED in scored.stderr
    again = json.loads(scored.stdout)
    assert again["test_sessions_in_training"] == metrics["test_sessions_in_training"] and any(SHARED in w for w in again["warnings"])


def test_whole_session_splits_give_no_such_warning(versions, tmp_path) -> None:
    result = train(versions["sessions"], tmp_path / "run")
    assert result.exit_code == 0, result.output
    assert SHARED not in result.stderr
    assert json.loads((tmp_path / "run" / "metrics.json").read_text())["test_sessions_in_training"] == []


def test_evaluate_on_another_version_names_the_test_sessions_the_run_trained_on(versions, tmp_path) -> None:
    """A run on whole sessions scored on the block-split version of other sessions: no
    overlap; scored on a version holding its own training sessions in test: warned."""
    assert train(versions["sessions"], tmp_path / "run").exit_code == 0
    other = runner.invoke(app, ["evaluate", str(tmp_path / "run"), "--dataset", versions["blocks"], "--json"])
    assert other.exit_code == 0 and json.loads(other.stdout)["test_sessions_in_training"] == [] and SHARED not in other.stderr
    config = json.loads((tmp_path / "run" / "config.json").read_text())
    config["train_sessions"] += blocks_sessions(versions["blocks"])  # as if it had trained on the block version's sessions too
    (tmp_path / "run" / "config.json").write_text(json.dumps(config))
    leaked = runner.invoke(app, ["evaluate", str(tmp_path / "run"), "--dataset", versions["blocks"], "--json"])
    assert leaked.exit_code == 0 and len(json.loads(leaked.stdout)["test_sessions_in_training"]) == 3 and SHARED in leaked.stderr


def test_a_crafted_train_sessions_field_is_one_line(versions, tmp_path) -> None:
    from cli_checks import refused

    assert train(versions["sessions"], tmp_path / "run").exit_code == 0
    config = json.loads((tmp_path / "run" / "config.json").read_text())
    (tmp_path / "run" / "config.json").write_text(json.dumps(config | {"train_sessions": [1, 2]}))
    refused(["evaluate", tmp_path / "run"], ["config.json", "train_sessions"])


def blocks_sessions(dataset: str) -> list[str]:
    from saeda_collect.dataset import open_version

    return sorted(set(open_version(dataset).window_table()["session_id"]))
