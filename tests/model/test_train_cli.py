"""saeda train / evaluate / predict through CliRunner on a tiny learnable dataset."""

from __future__ import annotations

import json

import pandas as pd
import pytest
import torch
from model_datasets import LABELS, build_dataset, make_session, train_run
from typer.testing import CliRunner

from saeda_collect.cli.main import app
from saeda_collect.session.reader import Session
from saeda_collect.windows import WindowParams, compute_windows
from saeda_model.methods.registry import METHODS
from saeda_model.transform import WindowTransform

pytestmark = pytest.mark.slow  # module fixtures train or start processes: not in the fast lane

runner = CliRunner()


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("train")
    ds = build_dataset(root)
    run, output = train_run(root, ds, "saeda", "--method", "saeda", "--labelled-per-class", "2", "--epochs", "3")
    return root, ds, run, output


def test_train_writes_the_run_folder(trained):
    _, ds, run, output = trained
    names = {p.name for p in run.iterdir()}
    assert {"config.json", "metrics.json", "predictions.csv", "confusion_matrix.png", "tsne.png", "model.pt"} <= names
    assert "accuracy" in output and str(run) in output
    config = json.loads((run / "config.json").read_text())
    assert config["dataset"]["version"] == "1.0.0" and config["spec"]["method"] == "saeda"
    assert config["spec"]["seed"] == 0 and config["hyper_parameters"]["beta"] == 0.25
    assert (
        config["counts"]["target_labelled"] == 2 * len(LABELS) and config["counts"]["target_unlabelled"] == 15
    )  # every train window is a pair
    assert config["saeda_version"]
    metrics = json.loads((run / "metrics.json").read_text())
    assert set(metrics["per_class"]) == set(LABELS) and 0.0 <= metrics["macro_f1"] <= 1.0
    assert sum(map(sum, metrics["confusion_matrix"])) == metrics["n"] == len(pd.read_csv(run / "predictions.csv"))
    for png in ("confusion_matrix.png", "tsne.png"):
        assert (run / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_checkpoint_loads_weights_only(trained):
    doc = torch.load(trained[2] / "model.pt", weights_only=True)
    assert doc["method"] == "SAEDA" and any(k.startswith("ae_target") for k in doc["weights"])


def test_evaluate_reproduces_the_metrics(trained):
    run = trained[2]
    result = runner.invoke(app, ["evaluate", str(run), "--json"])
    assert result.exit_code == 0, result.output
    again, saved = json.loads(result.output), json.loads((run / "metrics.json").read_text())
    assert again["accuracy"] == saved["accuracy"] and again["confusion_matrix"] == saved["confusion_matrix"]


def test_predict_gives_one_line_per_window_of_a_session(trained):
    root, _, run, _ = trained
    session = sorted((root / "sessions").iterdir())[0]
    result = runner.invoke(app, ["predict", str(run), str(session)])
    assert result.exit_code == 0, result.output
    lines = [line for line in result.output.splitlines() if line.startswith("window")]
    assert len(lines) == len(compute_windows(Session(session)))
    assert all(line.split()[-1] in LABELS for line in lines)


def test_target_only_with_all_labels_and_a_resized_stack_view(trained):
    root, ds, _, _ = trained
    run = root / "runs" / "target-only"
    args = [
        "train",
        f"{ds}@1.0.0",
        "--method",
        "target-only",
        "--labelled-per-class",
        "0",
        "--epochs",
        "40",
        "--view",
        "stack",
        "--size",
        "4x6",
        "--out",
        str(run),
    ]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    config = json.loads((run / "config.json").read_text())
    assert config["counts"]["target_labelled"] == 15 and config["counts"]["target_unlabelled"] == 15
    assert config["spec"]["view"] == {"view": "stack", "size": [4, 6]}
    assert config["transform"]["window"]["length_s"] == 5.0
    # with every label, the val split's held-out sessions decide when to stop
    assert torch.load(run / "model.pt", weights_only=True)["history"]["supervised"]["held_out"] == "validation windows"
    # radar levels separate the classes well: a supervised model must learn them
    assert json.loads((run / "metrics.json").read_text())["accuracy"] >= 0.8


def test_bad_requests_are_one_line_errors(trained):
    _, ds, run, _ = trained
    again = runner.invoke(app, ["train", f"{ds}@1.0.0", "--out", str(run)])
    assert again.exit_code == 2 and "already holds a run" in again.output
    bad = runner.invoke(app, ["train", f"{ds}@1.0.0", "--method", "magic", "--out", str(run.parent / "x")])
    assert bad.exit_code == 2 and "--method 'magic'" in bad.output
    missing = runner.invoke(app, ["evaluate", str(run.parent / "nothing")])
    assert missing.exit_code == 2 and "not a run folder" in missing.output


def test_non_default_windows_set_the_frames_a_window_holds(trained, tmp_path):
    """A 3 s window at 8 fps is 24 radar frames: the stack view takes the version's
    window length (it took 5 s, 40 channels, whatever the version said)."""
    ds = build_dataset(tmp_path, seconds=14.0, window_params=WindowParams(3.0, 2.0))
    run = tmp_path / "stack3"
    args = ["train", f"{ds}@1.0.0", "--method", "target-only", "--epochs", "3", "--view", "stack", "--size", "4x6", "--out", str(run)]
    assert runner.invoke(app, args).exit_code == 0
    model = torch.load(run / "model.pt", weights_only=True)
    assert model["fitted"]["shapes"]["target"] == [24, 4, 6] and model["inputs"]["window"]["length_s"] == 3.0
    # a run of 5 s windows is not scored on a version of 3 s windows
    refused = runner.invoke(app, ["evaluate", str(trained[2]), "--dataset", f"{ds}@1.0.0"])
    assert refused.exit_code == 2 and refused.output.count("\n") == 1
    assert "3 s long every 2 s" in refused.output and "5 s long every 3 s" in refused.output


def test_predict_refuses_a_session_of_another_task(trained, tmp_path):
    session = make_session(tmp_path, "320", 6.0, seed=1, task="sandpaper")
    result = runner.invoke(app, ["predict", str(trained[2]), str(session)])
    assert result.exit_code == 2 and "is a sandpaper session" in result.output and "predicts floor" in result.output


def test_settings_are_checked_before_any_window_is_decoded(trained, monkeypatch):
    _, ds, run, _ = trained
    import saeda_model.run

    monkeypatch.setattr(saeda_model.run, "decode_splits", lambda *a, **k: pytest.fail("decoded before checking --param"))
    unknown = runner.invoke(app, ["train", f"{ds}@1.0.0", "--param", "foo=1", "--out", str(run.parent / "p1")])
    assert unknown.exit_code == 2 and unknown.output.strip().count("\n") == 0 and "foo: not a setting of SAEDA" in unknown.output
    bad = runner.invoke(app, ["train", f"{ds}@1.0.0", "--param", "beta=-1", "--out", str(run.parent / "p2")])
    assert bad.exit_code == 2 and "beta=-1" in bad.output
    helped = " ".join(runner.invoke(app, ["train", "--help"]).output.split())
    assert all(name in helped for name in METHODS)  # the registry's names, not a list by hand


def test_fewer_labels_than_asked_is_said_and_recorded(trained):
    root, ds, _, _ = trained
    run = root / "runs" / "short"
    result = runner.invoke(
        app, ["train", f"{ds}@1.0.0", "--method", "target-only", "--labelled-per-class", "50", "--epochs", "2", "--out", str(run)]
    )
    assert result.exit_code == 0, result.output
    assert "warning: --labelled-per-class 50: only 5 available" in result.output
    config = json.loads((run / "config.json").read_text())
    assert config["labelled_per_class_requested"] == 50 and set(config["labelled_per_class_drawn"].values()) == {5}
    assert json.loads((run / "metrics.json").read_text())["warnings"]


def test_distill_trains_from_pairs_and_its_checkpoint_predicts(trained):
    root, ds, _, _ = trained
    run = root / "runs" / "distill"
    result = runner.invoke(
        app, ["train", f"{ds}@1.0.0", "--method", "distill", "--labelled-per-class", "1", "--epochs", "5", "--out", str(run)]
    )
    assert result.exit_code == 0, result.output
    doc = torch.load(run / "model.pt", weights_only=True)
    assert doc["method"] == "Distill" and doc["history"]["student"]["epochs"] >= 1
    again = runner.invoke(app, ["evaluate", str(run), "--json"])
    assert json.loads(again.output)["accuracy"] == json.loads((run / "metrics.json").read_text())["accuracy"]


def test_predict_live_on_the_simulated_radar(trained, tmp_path):
    root, ds, _, _ = trained
    run = root / "runs" / "live"
    train = ["train", f"{ds}@1.0.0", "--method", "target-only", "--epochs", "5", "--size", "8x8", "--out", str(run)]
    assert runner.invoke(app, train).exit_code == 0
    rrd = tmp_path / "live.rrd"
    result = runner.invoke(
        app, ["predict", str(run), "--live", "--simulate", "--label", "wet_tiles", "--duration", "8.5", "--rrd", str(rrd)]
    )
    assert result.exit_code == 0, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 2  # windows 0-5 s and 3-8 s are complete within 8.5 s
    assert lines[0].split()[:2] == ["0.0-", "5.0"] and lines[0].split()[-1] in LABELS
    from rerun.chunk import RrdReader

    assert RrdReader(str(rrd)).recordings(), "the .rrd holds the live recording"


def test_predict_live_needs_one_source(trained):
    result = runner.invoke(app, ["predict", str(trained[2]), "--live"])
    assert result.exit_code == 2 and "exactly one of --rig" in result.output


def test_regression_runs_report_r2_and_a_prediction_picture(tmp_path):
    ds = build_dataset(tmp_path, sessions_per_class=3, seconds=14.0, task="sandpaper")
    run = tmp_path / "run"
    args = ["train", f"{ds}@1.0.0", "--method", "target-only", "--labelled-per-class", "0", "--epochs", "30", "--out", str(run)]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["kind"] == "regression" and {"r2", "mse", "mae"} <= set(metrics) and "R^2" in result.output
    assert (run / "predictions.png").is_file() and (run / "tsne.png").is_file()
    predictions = pd.read_csv(run / "predictions.csv")
    assert set(predictions["truth"]) <= {59.5, 23.1, 9.2}  # ISO 6344 roughness of grits 120, 320, 1000
    assert set(predictions["unit"]) == {"um"}  # micrometres, beside every value
    assert metrics["mae"] == pytest.approx((predictions["truth"] - predictions["prediction"]).abs().mean())


def test_a_run_from_the_memory_mapped_cache_equals_one_from_memory(trained, monkeypatch):
    """--cache streams the decoded windows into .npy files and trains from their memory
    maps; the scores are the in-memory run's, and a second run does not decode again."""
    root, ds, run, _ = trained
    cache = root / "cache"
    common = ["train", f"{ds}@1.0.0", "--method", "saeda", "--labelled-per-class", "2", "--epochs", "3", "--cache", str(cache)]
    first = runner.invoke(app, [*common, "--out", str(root / "runs" / "cached")])
    assert first.exit_code == 0, first.output
    assert sorted(p.name for p in cache.rglob("*.npy")) == ["lidar.npy", "lidar.npy", "radar.npy", "radar.npy"]  # train, test
    monkeypatch.setattr(WindowTransform, "window_image", lambda *a: pytest.fail("decoded again"))
    again = runner.invoke(app, [*common, "--out", str(root / "runs" / "cached-again")])
    assert again.exit_code == 0, again.output
    scores = [json.loads((p / "metrics.json").read_text()) for p in (run, root / "runs" / "cached", root / "runs" / "cached-again")]
    assert scores[0]["confusion_matrix"] == scores[1]["confusion_matrix"] == scores[2]["confusion_matrix"]
    assert scores[0]["macro_f1"] == scores[1]["macro_f1"] == scores[2]["macro_f1"]
