"""What a newcomer tripped on, on the trainer side (issue 20, part 4): each a test that failed before its fix."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from cli_checks import refused
from model_datasets import make_session
from typer.testing import CliRunner

from saeda_collect.cli.main import app
from saeda_collect.dataset import add_sessions, init_dataset, tag_version
from saeda_collect.dataset.reader import open_version
from saeda_model.run import train_run
from saeda_model.run_config import RunSpec

runner = CliRunner()
FAST = ["--epochs", "2", "--size", "4x4"]


def tagged_dataset(root: Path, labels: list[str], *, sessions_per_class: int = 3, seconds: float = 14.0) -> Path:
    """root/ds, tagged 1.0.0: `sessions_per_class` sessions of each of `labels` (whole-session splits)."""
    paths = [
        make_session(root / "sessions", label, seconds, seed=10 * k + j)
        for k, label in enumerate(labels)
        for j in range(sessions_per_class)
    ]
    init_dataset(root / "ds", "floor")
    add_sessions(root / "ds", paths)
    tag_version(root / "ds", "1.0.0", "test release")
    return root / "ds"


@pytest.fixture(scope="module")
def two_classes(tmp_path_factory) -> Path:
    return tagged_dataset(tmp_path_factory.mktemp("two"), ["tiles", "thick_carpet"])


@pytest.mark.parametrize(
    "command",
    [
        ["train", "{ds}", "--method", "target-only", *FAST, "--out", "{tmp}/run"],
        ["sweep", "{ds}", "--methods", "target-only", "--budgets", "1", "--seeds", "1", *FAST, "--out", "{tmp}/sweep"],
        ["evaluate", "{tmp}/run", "--dataset", "{ds}"],
    ],
    ids=["train", "sweep", "evaluate"],
)
@pytest.mark.slow
def test_mains_head_is_refused_for_training_and_scoring_naming_the_tag_to_make(two_classes, tmp_path, command):
    if command[0] == "evaluate":
        train_run(RunSpec(dataset=f"{two_classes}@1.0.0", method="target-only", epochs=2), tmp_path / "run", pictures=False)
    args = [a.format(ds=two_classes, tmp=tmp_path) for a in command]
    refused(args, [str(two_classes), "main's head", "saeda dataset tag"])
    assert not (tmp_path / "sweep").exists()


@pytest.mark.slow
def test_a_run_records_the_snapshot_of_the_version_it_trained_on(two_classes, tmp_path):
    train_run(RunSpec(dataset=f"{two_classes}@1.0.0", method="target-only", epochs=2), tmp_path / "run", pictures=False)
    recorded = json.loads((tmp_path / "run" / "config.json").read_text())["dataset"]
    assert recorded["version"] == "1.0.0" and recorded["content_key"] == open_version(f"{two_classes}@1.0.0").snapshot_id


class _Labels:
    """The one thing label_budget reads of a train split: its labels by row."""

    def __init__(self, labels: list[str]) -> None:
        self._labels = np.array(labels)

    def labels(self, rows: np.ndarray) -> np.ndarray:
        return self._labels[rows]


def test_the_short_budget_warning_gives_each_class_its_own_count():
    from saeda_model.run import label_budget

    train = _Labels(["tiles"] + ["thick_carpet"] * 3 + ["wet_tiles"] * 5)
    budget = label_budget(train, np.arange(9), RunSpec(dataset="x@1.0.0", labelled_per_class=5))
    assert budget.warnings == ("--labelled-per-class 5: only 3 available for thick_carpet, 1 available for tiles",)


@pytest.mark.slow
def test_evaluate_on_a_version_with_more_classes_names_those_the_model_never_saw(two_classes, tmp_path):
    wider = tagged_dataset(tmp_path, ["tiles", "thick_carpet", "wet_tiles"])
    train_run(RunSpec(dataset=f"{two_classes}@1.0.0", method="target-only", epochs=2), tmp_path / "run", pictures=False)
    result = runner.invoke(app, ["evaluate", str(tmp_path / "run"), "--dataset", f"{wider}@1.0.0", "--json"])
    assert result.exit_code == 0, result.output
    warning = "warning: the model was trained on 2 classes (thick_carpet, tiles); the test split has wet_tiles, which it can never predict"
    assert warning in result.stderr
    metrics = json.loads(result.stdout)
    assert metrics["unseen_classes"] == ["wet_tiles"] and warning.removeprefix("warning: ") in metrics["warnings"]
    same = runner.invoke(app, ["evaluate", str(tmp_path / "run"), "--json"])
    assert same.exit_code == 0 and json.loads(same.stdout)["unseen_classes"] == [] and "warning" not in same.stderr


def test_each_stage_bar_stops_its_clock_when_its_stage_ends():
    """A 173 s run: teacher epochs end at 10 and 62 s, student epochs at 100 and 110 s,
    then predictions and pictures until 173 s. Each stage's time is its own (before: both
    clocks ran to the end, "teacher 2:43, student 1:50")."""
    import io

    from rich.console import Console

    from saeda_model.cli.commands import training_progress

    now, out = [0.0], io.StringIO()
    with training_progress(console=Console(file=out, width=120), get_time=lambda: now[0]) as (on_epoch, _):
        for t, stage, epoch in [(10, "teacher", 1), (62, "teacher", 2), (100, "student", 1), (110, "student", 2)]:
            now[0] = t
            on_epoch(stage, epoch, 200, 1.0, 0.5)
        now[0] = 173.0
    final = {line.split()[0]: line.split()[-1] for line in out.getvalue().splitlines() if line.strip()}
    assert final == {"teacher": "0:01:02", "student": "0:00:48"}, out.getvalue()


@pytest.mark.slow
def test_the_rig_protocol_on_a_version_without_unlabelled_windows_is_refused_before_decoding(two_classes, tmp_path, monkeypatch):
    from saeda_model.data import WindowDataset

    monkeypatch.setattr(WindowDataset, "decode", lambda *args, **kwargs: pytest.fail("a window was decoded before the refusal"))
    needs = [f"{two_classes}@1.0.0", "--protocol rig needs unlabelled windows"]
    refused(["train", f"{two_classes}@1.0.0", "--protocol", "rig", "--method", "distill", *FAST, "--out", tmp_path / "run"], needs)
    refused(
        [
            "sweep",
            f"{two_classes}@1.0.0",
            "--protocol",
            "rig",
            "--methods",
            "distill",
            "--budgets",
            "0",
            "--seeds",
            "1",
            *FAST,
            "--out",
            tmp_path / "sweep",
        ],
        needs,
    )


def test_a_long_dataset_path_in_the_sweep_curve_title_stays_inside_the_picture(tmp_path, monkeypatch):
    import saeda_model.pictures as pictures

    figures = []
    monkeypatch.setattr(pictures.plt, "close", figures.append)  # kept open, as saved, to measure its text
    rows = [{"direction": d, "method": "target-only", "budget": b, "mean": 0.5, "std": 0.1} for d in ("lidar -> radar",) for b in (1, 2, 5)]
    source = "/home/lab/projects/surface-classification/datasets/floor-with-wet-surfaces-2026@1.0.0"
    pictures.curve_picture(tmp_path / "curve.png", rows, "accuracy", f"floor ({source}): accuracy vs labelled target windows")
    (fig,) = figures
    renderer = fig.canvas.get_renderer()
    texts = [t for t in fig.texts + [ax.title for ax in fig.axes] if t.get_text()]
    assert any(source[:20] in t.get_text() for t in texts)
    for text in texts:
        box = text.get_window_extent(renderer)
        assert fig.bbox.x0 <= box.x0 and box.x1 <= fig.bbox.x1 and box.y1 <= fig.bbox.y1, (text.get_text(), box, fig.bbox)
    monkeypatch.undo()
    pictures.plt.close(fig)


@pytest.mark.slow
def test_local_sweep_workers_start_no_dashboard_and_take_no_fixed_port():
    """`--workers 2` beside another cluster printed dask's "Port 8787 is already in use"."""
    import socket
    import warnings

    from saeda_model.cluster import sweep_client

    with socket.socket() as taken, warnings.catch_warnings(record=True) as caught:
        taken.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        taken.bind(("127.0.0.1", 8787))  # as another cluster's dashboard holds it
        taken.listen()
        warnings.simplefilter("always")
        with sweep_client(None, 1) as client:
            assert client.submit(sum, [1, 2]).result() == 3
    assert not [w for w in caught if "already in use" in str(w.message)], [str(w.message) for w in caught]


@pytest.mark.slow
def test_a_sweep_whose_output_is_not_a_terminal_logs_a_line_per_finished_fit(two_classes, tmp_path):
    args = [
        "sweep",
        f"{two_classes}@1.0.0",
        "--methods",
        "target-only",
        "--budgets",
        "1",
        "--seeds",
        "2",
        "--directions",
        "lidar->radar",
        "--no-columns",
        *FAST,
        "--out",
        str(tmp_path / "sweep"),
    ]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    lines = [line for line in result.stderr.splitlines() if line.startswith("fit ")]
    assert [line.split(": accuracy ")[0] for line in lines] == [
        f"fit {i} of 2: lidar -> radar target-only k=1 seed {i - 1}" for i in (1, 2)
    ], result.stderr


def test_source_only_says_why_it_scores_near_or_below_chance():
    from saeda_model.diagnostics import source_only_note

    assert source_only_note("lidar", "radar", "classification", 8) == (
        "source-only: trained on lidar alone and scored on radar, a sensor it never saw: expected near or below chance "
        "(1/8 = 0.125); it is the floor that adaptation starts from"
    )
    assert "expected at or below a constant prediction (R^2 <= 0)" in source_only_note("radar", "lidar", "regression")
    assert "chance (1 / the number of classes)" in source_only_note("lidar", "radar", "classification")


@pytest.mark.slow
def test_train_and_sweep_of_source_only_print_the_reason_beside_the_score(two_classes, tmp_path):
    trained = runner.invoke(app, ["train", f"{two_classes}@1.0.0", "--method", "source-only", *FAST, "--out", str(tmp_path / "run")])
    assert trained.exit_code == 0, trained.output
    note = "warning: source-only: trained on lidar alone and scored on radar, a sensor it never saw: expected near or below chance (1/2 = 0.500)"
    assert note in trained.stderr
    assert note.removeprefix("warning: ") in json.loads((tmp_path / "run" / "metrics.json").read_text())["warnings"][-1]
    swept = runner.invoke(
        app,
        [
            "sweep",
            f"{two_classes}@1.0.0",
            "--methods",
            "source-only",
            "--budgets",
            "1",
            "--seeds",
            "1",
            "--directions",
            "lidar->radar",
            "--no-columns",
            *FAST,
            "--out",
            str(tmp_path / "sweep"),
        ],
    )
    assert swept.exit_code == 0 and "note: source-only: trained on lidar alone and scored on radar" in swept.stderr, swept.output
