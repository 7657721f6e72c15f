"""Sessions without a label: captured --unlabelled, labelled later window by window, train-split pairs in a dataset."""

import json
import math

import pytest
from capture_fakes import FakeSensor
from labelled_sessions import make_session as small_session
from model_datasets import build_dataset, make_session
from typer.testing import CliRunner

from saeda_collect.capture import run
from saeda_collect.cli.main import app
from saeda_collect.dataset import SplitParams, add_sessions, init_dataset, open_version
from saeda_collect.dataset.labels import DatasetLabels
from saeda_collect.dataset.splits import SplitInput, assign_splits
from saeda_collect.dataset.stats import frame_ranges
from saeda_collect.labels import LabelRequest, SessionLabels, set_labels
from saeda_collect.session.reader import Session
from saeda_collect.windows import SensorSpan, Window

runner = CliRunner()


def _run(*args):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture
def fake_drivers(monkeypatch):
    built = []

    def make(config):
        sensor = FakeSensor(config.name, config.fps, (4, 6), "uint16" if config.name == "lidar" else "uint8")
        sensor.config = config
        built.append(sensor)
        return sensor

    monkeypatch.setattr(run, "make_sensor", make)
    return built


def _rig_file(tmp_path):
    rig = tmp_path / "rig.toml"
    rig.write_text('name = "bench"\n[sensors.lidar]\ndriver = "simulated"\nfps = 17\n[sensors.radar]\ndriver = "simulated"\nfps = 8\n')
    return rig


@pytest.mark.slow
def test_capture_unlabelled_from_a_rig_stores_a_null_label(tmp_path, fake_drivers):
    out = tmp_path / "out"
    result = _run("capture", "--rig", _rig_file(tmp_path), "--task", "floor", "--unlabelled", "--duration", "0.6", "--out", out, "--quiet")
    assert result.exit_code == 0, result.output
    (folder,) = list(out.iterdir())
    session = Session(folder)
    assert session.label is None and session.record.label is None and "-unlabelled-" in session.session_id
    info = json.loads(_run("session", "info", folder, "--json").output)
    assert info["label"] is None and info["simulation"] == {"seed": None, "surface": None, "route": None}
    assert "label unlabelled" in _run("session", "info", folder).output
    listing = _run("session", "list", out)
    assert listing.exit_code == 0 and "unlabelled" in listing.output
    windows = _run("session", "windows", folder)
    assert windows.exit_code == 0, windows.output


@pytest.mark.slow
def test_simulated_unlabelled_capture_renders_the_surface_but_stores_no_label(tmp_path, fake_drivers):
    result = _run(
        "capture",
        "--simulate",
        "--task",
        "floor",
        "--label",
        "wet_tiles",
        "--unlabelled",
        "--duration",
        "0.6",
        "--out",
        tmp_path,
        "--quiet",
    )
    assert result.exit_code == 0, result.output
    (folder,) = list(tmp_path.iterdir())
    session = Session(folder)
    assert session.label is None and "wet_tiles" not in session.session_id
    assert {s.config.get("surface") for s in fake_drivers} == {"wet_tiles"}
    assert {s["surface"] for s in session.record.rig["sensors"].values()} == {"wet_tiles"}
    assert SessionLabels(folder).state(session.session_id).default is None


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--label", "tiles", "--unlabelled"], "exactly one of --label LABEL or --unlabelled"),
        ([], "exactly one of --label LABEL or --unlabelled"),
    ],
)
def test_a_rig_capture_needs_exactly_one_of_label_and_unlabelled(tmp_path, fake_drivers, args, message):
    result = _run("capture", "--rig", _rig_file(tmp_path), "--task", "floor", *args, "--duration", "1", "--out", tmp_path / "out")
    assert result.exit_code == 2 and message in result.output and len(result.output.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists() and fake_drivers == []


def test_a_simulated_unlabelled_capture_still_needs_a_surface(tmp_path, fake_drivers):
    result = _run("capture", "--simulate", "--task", "floor", "--unlabelled", "--duration", "1", "--out", tmp_path / "out")
    assert result.exit_code == 2 and "--simulate needs --label SURFACE" in result.output
    assert len(result.output.strip().splitlines()) == 1 and not (tmp_path / "out").exists()


@pytest.mark.slow
def test_windows_of_an_unlabelled_session_are_labelled_with_history(tmp_path):
    folder = small_session(tmp_path, 20.0, label=None)
    result = _run("label", "set", folder, "--window", 1, "--label", "leather", "--annotator", "ann")
    assert result.exit_code == 0, result.output
    assert "window 1: unlabelled -> leather" in result.output
    assert _run("label", "set", folder, "--from", 6.0, "--to", 14.0, "--label", "tiles", "--annotator", "bob").exit_code == 0
    csv = tmp_path / "labels.csv"
    csv.write_text("window,label\n0,wet_tiles\n")
    assert _run("label", "import", csv, "--target", folder, "--annotator", "cy").exit_code == 0

    doc = json.loads(_run("label", "show", folder, "--json", "--history").output)["sessions"][0]
    assert doc["default"] is None
    assert [w["label"] for w in doc["windows"]] == ["wet_tiles", "leather", "tiles", "tiles", None]
    assert [(c["window"], c["old"], c["new"], c["annotator"]) for c in doc["history"]] == [
        (1, None, "leather", "ann"),
        (2, None, "tiles", "bob"),
        (3, None, "tiles", "bob"),
        (0, None, "wet_tiles", "cy"),
    ]
    text = _run("label", "show", folder, "--history").output
    assert "captured as unlabelled" in text and "unlabelled -> leather" in text
    table = _run("session", "windows", folder)
    assert table.exit_code == 0 and table.output.splitlines()[-1].split()[-2] == "unlabelled"
    rows = json.loads(_run("session", "windows", folder, "--json").output)["windows"]
    assert rows[4]["label"] is None and rows[1]["label"] == "leather"


def test_unlabelled_review_names_the_windows_unlabelled(tmp_path):
    from saeda_collect.review import open_review
    from saeda_collect.review.segments import window_table

    folder = small_session(tmp_path, 20.0, label=None)
    set_labels(SessionLabels(folder), [LabelRequest("tiles", window=0)], "ann")
    item = open_review(folder)
    assert [w.label for w in item.windows] == ["tiles", "unlabelled", "unlabelled", "unlabelled", "unlabelled"]
    assert "unlabelled -> tiles" in window_table(item.windows)


@pytest.mark.slow
def test_unlabelled_sessions_are_train_pairs_in_a_dataset(tmp_path):
    path = build_dataset(tmp_path, sessions_per_class=3, seconds=12.0, unlabelled_per_class=1)
    v = open_version(f"{path}@1.0.0")
    unlabelled = [sid for sid in v.sessions() if v.session(sid).label is None]
    assert len(unlabelled) == 3 and all(v.record.sessions[sid].label is None for sid in unlabelled)
    assert all(set(v.splits(sid)) == {"train"} for sid in unlabelled)
    assert set(v.record.splits.modes) == {"tiles", "thick_carpet", "wet_tiles"}

    table = v.window_table()
    assert not set(table.session_id) & set(unlabelled) and table["labelled"].all() and table["label"].notna().all()
    full = v.window_table(include_unlabelled=True)
    pairs = full[full.session_id.isin(unlabelled)]
    assert len(pairs) == sum(len(v.windows(sid)) for sid in unlabelled) == len(full) - len(table)
    assert pairs["label"].isna().all() and pairs["target"].isna().all() and not pairs["labelled"].any()
    assert set(pairs["split"]) == {"train"}

    # The train statistics count the unlabelled train windows' frames too.
    frames = {sid: sum(hi - lo for lo, hi in frame_ranges(v.windows(sid), v.splits(sid), "lidar")) for sid in v.sessions()}
    assert v.stats["lidar"].n_frames == sum(frames.values()) > sum(n for sid, n in frames.items() if sid not in unlabelled)

    info = json.loads(_run("dataset", "info", f"{path}@1.0.0", "--json").output)
    assert info["unlabelled_windows"] == len(pairs)
    assert all(info["sessions"][sid]["label"] is None for sid in unlabelled)
    text = _run("dataset", "info", f"{path}@1.0.0")
    assert text.exit_code == 0 and f"{len(pairs)} unlabelled window(s)" in text.output


@pytest.mark.slow
def test_labelling_a_window_of_an_unlabelled_session_makes_it_a_labelled_train_window(tmp_path):
    labelled = [make_session(tmp_path / "s", "tiles", 12.0, seed=i) for i in range(3)]
    pairs = make_session(tmp_path / "s", "wet_tiles", 12.0, seed=9, unlabelled=True)
    ds = tmp_path / "ds"
    init_dataset(ds, "floor")
    add_sessions(ds, [*labelled, pairs])
    sid = Session(pairs).session_id
    head = open_version(str(ds))
    before, splits_before = head.window_table(include_unlabelled=True), {s: head.splits(s) for s in head.sessions()}
    result = _run("label", "set", ds, "--session", sid, "--window", 1, "--label", "wet_tiles", "--annotator", "ann")
    assert result.exit_code == 0 and "unlabelled -> wet_tiles" in result.output, result.output

    v = open_version(str(ds))
    table = v.window_table()
    row = table[(table.session_id == sid)]
    assert list(row.window) == [1] and list(row.label) == ["wet_tiles"] and list(row.split) == ["train"] and row.labelled.all()
    assert {s: v.splits(s) for s in v.sessions()} == splits_before and v.labels(sid).history[0].old is None
    after = v.window_table(include_unlabelled=True)
    assert len(after) == len(before) and after["labelled"].sum() == before["labelled"].sum() + 1
    assert DatasetLabels(ds).state(sid).label(0) is None


@pytest.mark.slow
def test_regression_windows_without_a_label_have_nan_targets(tmp_path):
    paths = [make_session(tmp_path / "s", "320", 12.0, seed=i, task="sandpaper") for i in range(3)]
    paths.append(make_session(tmp_path / "s", "120", 12.0, seed=9, task="sandpaper", unlabelled=True))
    ds = tmp_path / "ds"
    init_dataset(ds, "sandpaper")
    add_sessions(ds, paths)
    table = open_version(str(ds)).window_table(include_unlabelled=True)
    assert set(table[table.labelled].target) == {23.1}
    assert all(math.isnan(t) for t in table[~table.labelled.astype(bool)].target)


def _windows(n: int) -> list[Window]:
    return [Window(i, 3.0 * i, 3.0 * i + 5.0, {"lidar": SensorSpan(30 * i, 30 * i + 50, 1.0)}, False, ()) for i in range(n)]


def test_splits_put_every_unlabelled_window_in_train_and_leave_the_classes_as_they_were():
    labelled = [SplitInput(f"{label}{i}", label, _windows(10)) for label in "ab" for i in range(3)]
    unlabelled = [SplitInput(f"u{i}", None, _windows(98)) for i in range(2)]
    splits, summary = assign_splits(labelled + unlabelled, SplitParams(seed=1))
    alone, _ = assign_splits(labelled, SplitParams(seed=1))
    assert all(splits[item.session_id] == ["train"] * 98 for item in unlabelled)
    assert {sid: s for sid, s in splits.items() if not sid.startswith("u")} == alone
    assert set(summary["modes"]) == {"a", "b"}
