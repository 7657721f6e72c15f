"""saeda sweep on a tiny grid: cells, the mean/std table, the five columns, the curve."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from model_datasets import build_dataset
from typer.testing import CliRunner

from saeda_collect.cli.main import app
from saeda_collect.dataset import open_version
from saeda_collect.errors import ConfigError
from saeda_model.data import WindowDataset
from saeda_model.run import protocol_rows
from saeda_model.run_config import RunSpec
from saeda_model.sweep import SweepGrid, aggregate
from saeda_model.transform import ViewSpec, WindowTransform

pytestmark = pytest.mark.slow  # module fixtures train or start processes: not in the fast lane

runner = CliRunner()


def test_sweep_writes_table_columns_and_curve(tmp_path):
    ds = build_dataset(tmp_path, sessions_per_class=3, seconds=20.0)
    out = tmp_path / "sweep"
    args = [
        "sweep",
        f"{ds}@1.0.0",
        "--methods",
        "target-only,coral",
        "--budgets",
        "1,2",
        "--seeds",
        "2",
        "--epochs",
        "2",
        "--param",
        "coral.coral_weight=0.5",
        "--out",
        str(out),
    ]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    cells = pd.read_csv(out / "cells.csv")
    # 2 directions x 2 methods x 2 budgets x 2 seeds, then 2 sensors alone and fusion, 2 seeds each
    assert len(cells) == 16 + 6
    assert set(cells[cells.direction == "lidar + radar"].method) == {"fusion"}  # the two-encoder Fusion method
    table = json.loads((out / "table.json").read_text())
    assert table["metric"] == "accuracy" and table["version"] == "1.0.0"
    row = next(r for r in table["rows"] if r["direction"] == "lidar -> radar" and r["method"] == "coral" and r["budget"] == 2)
    seeds = cells[(cells.direction == "lidar -> radar") & (cells.method == "coral") & (cells.budget == 2)]["score"]
    assert row["count"] == 2 and row["mean"] == pytest.approx(seeds.mean()) and row["std"] == pytest.approx(seeds.std())
    columns = pd.read_csv(out / "columns.csv", keep_default_na=False)
    assert list(columns.columns) == ["method", "radar alone", "lidar alone", "radar -> lidar", "lidar -> radar", "lidar + radar"]
    assert columns["method"].tolist() == ["supervised (all labels)", "target-only", "coral"]
    assert "±" in columns.loc[0, "lidar + radar"] and columns.loc[0, "radar -> lidar"] == ""
    assert (out / "curve.png").read_bytes()[:4] == b"\x89PNG"
    assert "five columns" in result.output
    assert table["grid"]["params"] == {"coral": {"coral_weight": 0.5}}


def test_train_refuses_fusion_and_points_to_the_sweep(tmp_path):
    result = runner.invoke(app, ["train", "unused@1.0.0", "--method", "fusion", "--out", str(tmp_path / "run")])
    assert result.exit_code == 2 and "saeda sweep" in result.output


def test_grid_parsing_and_errors():
    grid = SweepGrid.parse("x@1.0.0", "saeda,target-only", "10,1,5,2", 3, "lidar->radar")
    assert grid.budgets == (1, 2, 5, 10) and grid.reference_budget == 5 and grid.sensors == ["lidar", "radar"]
    assert SweepGrid.parse("x", "saeda", "1,2,20", 1, "lidar->radar").reference_budget == 2
    with pytest.raises(Exception, match="--method 'nope'"):
        SweepGrid.parse("x", "nope", "1", 1, "lidar->radar")
    with pytest.raises(Exception, match="directions like"):
        SweepGrid.parse("x", "saeda", "1", 1, "lidar-radar")


def test_aggregate_gives_mean_and_std_over_seeds():
    cells = pd.DataFrame({"direction": ["a"] * 3, "method": ["m"] * 3, "budget": [1] * 3, "seed": [0, 1, 2], "score": [0.5, 0.7, 0.9]})
    row = aggregate(cells).iloc[0]
    assert row["mean"] == pytest.approx(0.7) and row["std"] == pytest.approx(0.2) and row["count"] == 3


@pytest.fixture(scope="module")
def with_pairs(tmp_path_factory):
    """3 labelled sessions per class (whole-session splits) and 1 unlabelled one."""
    root = tmp_path_factory.mktemp("pairs")
    return open_version(f"{build_dataset(root, sessions_per_class=3, seconds=14.0, unlabelled_per_class=1)}@1.0.0")


def test_protocols_decide_labels_and_pairs(with_pairs):
    transform = WindowTransform.for_version(with_pairs, ["lidar", "radar"], ViewSpec("meanstd", (4, 4)))
    train = WindowDataset(with_pairs, transform, split="train", include_unlabelled=True)
    unlabelled = set(np.flatnonzero(~train.labelled).tolist())
    source, drawn, pairs = protocol_rows(train, RunSpec(dataset="x", labelled_per_class=1))
    assert len(drawn) == 3 and set(pairs.tolist()) == set(range(len(train))) and not unlabelled & set(source)
    source, drawn, pairs = protocol_rows(train, RunSpec(dataset="x", labelled_per_class=None, protocol="rig"))
    assert set(pairs.tolist()) == unlabelled and set(drawn) == set(source) == set(np.flatnonzero(train.labelled).tolist())
    with pytest.raises(ConfigError, match="keep at least one labelled"):
        protocol_rows(train, RunSpec(dataset="x", protocol="rig", hidden_sessions=1))  # one labelled train session per class


def test_rig_sweep_trains_distill_on_the_unlabelled_sessions(with_pairs, tmp_path):
    out = tmp_path / "rig"
    args = [
        "sweep",
        with_pairs.address,
        "--protocol",
        "rig",
        "--methods",
        "target-only,distill",
        "--budgets",
        "0",
        "--seeds",
        "1",
        "--epochs",
        "2",
        "--directions",
        "lidar->radar",
        "--size",
        "4x4",
        "--out",
        str(out),
    ]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    cells = pd.read_csv(out / "cells.csv")
    assert set(cells[cells.direction == "lidar -> radar"].method) == {"target-only", "distill"} and set(cells.budget) == {0}
    assert json.loads((out / "table.json").read_text())["grid"]["protocol"] == "rig"
    again = runner.invoke(app, args)
    assert again.exit_code == 2 and "already exists" in again.output


def test_sweep_refuses_settings_of_a_method_it_does_not_run(with_pairs, tmp_path):
    result = runner.invoke(
        app, ["sweep", with_pairs.address, "--methods", "target-only", "--param", "saeda.beta=1", "--out", str(tmp_path / "s")]
    )
    assert result.exit_code == 2 and "method 'saeda' is not in this sweep" in result.output
