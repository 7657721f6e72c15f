"""`saeda label suggest --run`: a trained run labels the segments through the
`saeda.window_predictors` entry point that saeda_model registers (the lab side never imports it)."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from cli_checks import refused
from model_datasets import LABELS, LIDAR, RADAR, build_dataset, lidar_frame, make_session, radar_frame, train_run
from session_clock import backdated_start
from typer.testing import CliRunner

from saeda_collect.cli.main import app
from saeda_collect.config import simulated_rig
from saeda_collect.devices.base import Frame
from saeda_collect.session.reader import Session
from saeda_collect.session.writer import SessionWriter
from saeda_collect.suggestions.plugins import predict_windows
from saeda_collect.windows import DEFAULT_STRIDE_S, compute_windows

pytestmark = [pytest.mark.slow, pytest.mark.train]  # trains a run

runner = CliRunner()
CHANGE_S = 15.0


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("suggest-run")
    ds = build_dataset(root)
    run, _ = train_run(root, ds, "target-only", "--method", "target-only", "--labelled-per-class", "0", "--epochs", "40")
    return ds, run


def _route(out: Path, seconds: float = 30.0) -> Path:
    """An unlabelled session of the tiny dataset's frames: tiles, then wet_tiles from CHANGE_S."""
    writer = SessionWriter(out, rig=simulated_rig(), sensors={"lidar": LIDAR, "radar": RADAR}, task="floor", label=None)
    t0, rng = backdated_start(writer, seconds), np.random.default_rng(7)
    for sensor, info in (("lidar", LIDAR), ("radar", RADAR)):
        for i in range(int(info.fps * seconds)):
            k = LABELS.index("tiles" if i / info.fps < CHANGE_S else "wet_tiles")
            data = lidar_frame(rng, k, i) if sensor == "lidar" else radar_frame(rng, k)
            writer.add(sensor, Frame(data, t0 + int(i * 1e9 / info.fps), i))
    return writer.close()


def test_a_run_labels_the_segments_of_a_route_with_its_confidence(trained, tmp_path):
    _, run = trained
    session = _route(tmp_path)
    result = runner.invoke(app, ["label", "suggest", str(session), "--run", str(run), "--json"])
    assert result.exit_code == 0, result.output
    doc = json.loads(result.output)["sessions"][0]
    assert doc["run"] == str(run) and len(doc["change_points_s"]) == 1 and abs(doc["change_points_s"][0] - CHANGE_S) <= DEFAULT_STRIDE_S
    assert [s["label"] for s in doc["segments"]] == [
        "tiles",
        "wet_tiles",
    ]  # a supervised radar model separates these levels (accuracy >= 0.8)
    assert all(1 / len(LABELS) < s["confidence"] <= 1.0 for s in doc["segments"])
    assert doc["check"][0]["why"] == "edge" and {c["why"] for c in doc["check"][1:]} <= {"disagrees with its segment", "low confidence"}
    text = runner.invoke(app, ["label", "suggest", str(session), "--run", str(run)]).output.splitlines()
    assert text[0].endswith(f"labelled by the run {run}") and text[2].split()[3] == "tiles"


def test_the_predictor_gives_each_window_the_softmax_maximum_of_its_class(trained, tmp_path):
    from saeda_model.evaluate import load_model, session_images

    _, run = trained
    session = Session(_route(tmp_path))
    predictions = predict_windows(str(run), session)
    windows = compute_windows(session)
    assert [(p.start_s, p.end_s) for p in predictions] == [(w.start_s, w.end_s) for w in windows]
    model, _, transform = load_model(run)
    _, images = session_images(session, "radar", transform.restricted(["radar"]))
    probabilities = model.predict_proba(images)
    assert np.allclose(probabilities.sum(axis=1), 1.0) and probabilities.shape == (len(windows), len(LABELS))
    assert [p.label for p in predictions] == list(model.predict(images))
    assert [p.confidence for p in predictions] == pytest.approx(probabilities.max(axis=1).tolist())


def test_a_session_of_a_dataset_is_labelled_by_the_run_too(trained):
    ds, run = trained
    from saeda_collect.dataset import open_version

    version = open_version(f"{ds}@1.0.0")
    sid = next(s for s in version.sessions() if version.session(s).label == "thick_carpet")
    result = runner.invoke(app, ["label", "suggest", f"{ds}@1.0.0", "--session", sid, "--run", str(run), "--json"])
    assert result.exit_code == 0, result.output
    assert [s["label"] for s in json.loads(result.output)["sessions"][0]["segments"]] == ["thick_carpet"]


def test_a_missing_run_folder_is_named_in_one_line(tmp_path):
    session = make_session(tmp_path, "tiles", 8.0, seed=0)
    refused(["label", "suggest", session, "--run", tmp_path / "no-run"], ["no-run", "not a run folder"])


def test_a_run_of_another_task_is_refused_in_one_line(trained, tmp_path):
    _, run = trained
    sand = make_session(tmp_path, "320", 12.0, seed=1, task="sandpaper")
    result = runner.invoke(app, ["label", "suggest", str(sand), "--run", str(run)])
    assert result.exit_code == 2 and result.output.strip().count("\n") == 0
    assert "is a sandpaper session; the run" in result.output and "predicts floor" in result.output


def test_a_regression_run_names_the_grit_nearest_its_roughness():
    from saeda_model.window_predictions import _labels

    model = SimpleNamespace(predict=lambda images: np.array([58.0, 24.0, 10.1]))
    assert _labels(model, np.zeros((3, 1, 4, 4)), "sandpaper") == (["120", "320", "1000"], [None, None, None])
