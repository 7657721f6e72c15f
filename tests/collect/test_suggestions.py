"""Suggestions from a session's own frames: change points where a route changes surface,
segments, the windows to check, `saeda label suggest` (text, JSON, bad input), the lane in
the review recording, and the pad's n / s following them."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from cli_checks import refused
from review_sessions import blueprint_views, read_rrd
from typer.testing import CliRunner

from saeda_collect.annotate.annotation import Annotation
from saeda_collect.annotate.scripted import ScriptedViewer
from saeda_collect.cli.main import app
from saeda_collect.demo_data import route_sessions
from saeda_collect.errors import ConfigError
from saeda_collect.labels import SessionLabels
from saeda_collect.session.reader import Session
from saeda_collect.simulation.route import Leg, change_times
from saeda_collect.suggestions import WindowPrediction, plugins, suggest
from saeda_collect.suggestions import changes as changes_module
from saeda_collect.suggestions.changes import change_points
from saeda_collect.suggestions.features import FeatureSeries
from saeda_collect.windows import DEFAULT_STRIDE_S, compute_windows

pytestmark = pytest.mark.slow  # module fixtures render simulated route sessions

LEGS = (Leg("tiles", 20.0), Leg("leather", 20.0), Leg("wet_tiles", 20.0))  # tiles -> leather: the faintest change of the calibration
runner = CliRunner()


@pytest.fixture(scope="module")
def sessions(tmp_path_factory) -> list[Path]:
    """The route in three scenes (scene seeds 0-2)."""
    folder = tmp_path_factory.mktemp("routes")
    return route_sessions(folder, "floor", [LEGS] * 3, [0, 1, 2])


def _suggested(path: Path):
    session = Session(path)
    windows = compute_windows(session)
    return session, windows, suggest(session, windows)


def test_change_points_fall_within_a_stride_of_the_route_in_every_scene(sessions):
    # The calibration's location errors were 0.27-0.30 s on average, none beyond 2 s (docs/decisions.md, D-14).
    for path in sessions:
        _, windows, found = _suggested(path)
        assert len(found.change_points_s) == 2, found.change_points_s
        assert np.abs(np.subtract(found.change_points_s, change_times(LEGS))).max() <= DEFAULT_STRIDE_S
        assert [s.start_s for s in found.segments] == [windows[0].start_s, *found.change_points_s]
        assert found.segments[-1].end_s >= windows[-1].end_s and found.details["penalty"] == "1.5 x ln(bins)"


def test_the_windows_to_check_first_are_one_edge_window_per_change(sessions):
    _, windows, found = _suggested(sessions[0])
    assert found.check_why == ("edge", "edge")
    for i, change in zip(found.check_order, found.change_points_s, strict=True):
        assert windows[i].start_s < change < windows[i].end_s  # it shows both surfaces


def test_a_session_of_one_surface_is_one_segment(tmp_path):
    path = route_sessions(tmp_path, "floor", [(Leg("wet_leather", 40.0),)], [5])[0]
    _, windows, found = _suggested(path)
    assert found.change_points_s == () and found.check_order == ()
    assert len(found.segments) == 1 and found.segments[0].start_s == windows[0].start_s


def test_a_long_series_is_searched_averaged_then_each_change_placed_at_full_resolution(monkeypatch):
    monkeypatch.setattr(changes_module, "MAX_BINS", 300)  # the kernel search holds a bins x bins matrix: at most 300 here
    rng = np.random.default_rng(0)
    truth = [250, 1100, 1700]  # bins of 0.5 s
    levels = np.repeat([0.0, 3.0, 1.0, 4.0], np.diff([0, *truth, 2000]))
    values = np.stack([levels + rng.normal(0, 1, 2000), -levels + rng.normal(0, 1, 2000)], axis=1)
    found = change_points(FeatureSeries(0.0, 0.5, values, ("a", "b")))
    assert len(found) == 3 and np.abs(np.subtract(found, np.multiply(truth, 0.5))).max() <= 1.0  # 2 bins: finer than 7 averaged ones


def test_a_run_labels_each_segment_by_majority_and_lists_the_windows_it_doubts(sessions):
    session, windows, plain = _suggested(sessions[0])
    first_end = plain.change_points_s[0]
    predictions = [WindowPrediction(w.start_s, w.end_s, "tiles" if w.end_s <= first_end else "leather", 0.9) for w in windows]
    predictions[2] = WindowPrediction(windows[2].start_s, windows[2].end_s, "thin_carpet", 0.4)  # one doubt inside segment 1
    found = suggest(session, windows, predictions=predictions, run="runs/x")
    first, second = found.segments[:2]
    assert (first.label, second.label) == ("tiles", "leather")
    inside = [w for w in windows if w.end_s <= first_end]
    assert first.confidence == pytest.approx((0.9 * (len(inside) - 1) + 0.4) / len(inside))
    assert found.check_order[: len(plain.check_order)] == plain.check_order  # edges first
    assert found.check_order[len(plain.check_order)] == 2 and found.check_why[len(plain.check_order)] == "disagrees with its segment"
    listed = [windows[i] for i in found.check_order[len(plain.check_order) :]]
    assert all(
        a.end_s <= b.start_s or b.end_s <= a.start_s for k, a in enumerate(listed) for b in listed[k + 1 :]
    )  # overlapping windows once
    with pytest.raises(ConfigError, match="window 0 .* has no prediction"):
        suggest(session, windows, predictions=[WindowPrediction(w.start_s + 1, w.end_s + 1, "tiles") for w in windows])


def test_label_suggest_prints_segments_and_windows_to_check_as_text_and_json(sessions):
    path = sessions[0]
    text = runner.invoke(app, ["label", "suggest", str(path)])
    assert text.exit_code == 0, text.output
    lines = text.output.splitlines()
    assert lines[0] == f"{Session(path).session_id}: 3 segment(s), 2 change point(s)"
    assert lines[2].split()[:2] == ["1", "0.00"] and lines[-1].startswith("  check first: w6 (18.0-23.0 s, edge), w")
    doc = json.loads(runner.invoke(app, ["label", "suggest", str(path), "--json"]).output)["sessions"][0]
    assert [s["label"] for s in doc["segments"]] == [None] * 3 and doc["run"] is None
    assert doc["change_points_s"] == [s["start_s"] for s in doc["segments"][1:]]
    assert [c["why"] for c in doc["check"]] == ["edge", "edge"] and doc["check"][0]["window"] == 6


def test_label_suggest_of_a_dataset_lists_every_session_or_the_one_asked_for(sessions, tmp_path):
    from saeda_collect.dataset import add_sessions, init_dataset, tag_version

    init_dataset(tmp_path / "ds", "floor")
    add_sessions(tmp_path / "ds", sessions[:2])
    tag_version(tmp_path / "ds", "1.0.0", "routes")
    doc = json.loads(runner.invoke(app, ["label", "suggest", f"{tmp_path / 'ds'}@1.0.0", "--json"]).output)
    ids = sorted(Session(p).session_id for p in sessions[:2])
    assert sorted(s["session_id"] for s in doc["sessions"]) == ids and all(len(s["segments"]) == 3 for s in doc["sessions"])
    one = json.loads(runner.invoke(app, ["label", "suggest", str(tmp_path / "ds"), "--session", ids[1], "--json"]).output)
    assert [s["session_id"] for s in one["sessions"]] == [ids[1]]
    refused(["label", "suggest", tmp_path / "ds", "--session", "nope"], ["no session 'nope'"])


def test_bad_requests_are_one_line_errors(sessions, tmp_path, monkeypatch):
    refused(["label", "suggest", tmp_path / "missing"], ["missing"])
    refused(["label", "suggest", sessions[0], "--budget", "0"], ["--budget 0"])
    refused(["label", "suggest", sessions[0], "--budget", "3", "--session", "x"], ["drop --session"])
    refused(["review", sessions[0], "--run", tmp_path / "no-run", "--out", tmp_path / "r.rrd"], ["give --suggest too"])
    monkeypatch.setattr(plugins, "entry_points", lambda group: [])  # a lab install where nothing lends the selection
    refused(
        ["label", "suggest", sessions[0], "--budget", "3"],
        ["no 'saeda.label_budget' entry point is installed", "pip install 'saeda[train]'"],
    )


def test_budget_prints_the_windows_the_installed_selection_chose(sessions, monkeypatch):
    calls = []

    def select(target, budget, *, run, seed=0):
        calls.append((target, budget, run, seed))
        return [{"session_id": "s1", "window": 4, "why": "margin 0.02"}, {"session_id": "s2", "window": 0, "why": "random"}][:budget]

    point = SimpleNamespace(name="selection", load=lambda: select)
    monkeypatch.setattr(plugins, "entry_points", lambda group: [point] if group == plugins.LABEL_BUDGET else [])
    result = runner.invoke(app, ["label", "suggest", str(sessions[0]), "--budget", "2", "--run", "runs/r"])
    assert result.exit_code == 0, result.output
    assert result.output.splitlines() == ["label these 2 window(s) first:", "  s1 w4: margin 0.02", "  s2 w0: random"]
    assert calls == [(str(sessions[0]), 2, "runs/r", 0)]
    doc = json.loads(runner.invoke(app, ["label", "suggest", str(sessions[0]), "--budget", "1", "--json"]).output)
    assert doc == {"budget": 1, "windows": [{"session_id": "s1", "window": 4, "why": "margin 0.02"}]}
    point.load = lambda: lambda target, budget, **kw: [{"session_id": 3}]
    refused(["label", "suggest", sessions[0], "--budget", "1"], ["not a row with session_id, window and why"])


def test_the_review_recording_shows_the_suggested_segments_as_a_lane(sessions, tmp_path):
    out = tmp_path / "r.rrd"
    result = runner.invoke(app, ["review", str(sessions[0]), "--suggest", "--out", str(out)])
    assert result.exit_code == 0, result.output
    lane = read_rrd(out)["suggested/segments"]
    assert lane.values("StateChange:state") == ["segment 1", "segment 2", "segment 3", ""]
    found = _suggested(sessions[0])[2]
    assert lane.rows["session_time"][1] == round(found.change_points_s[0] * 1e9)
    lanes = blueprint_views(out)["windows, gaps, unpaired"][2]
    assert lanes[0] == "/suggested/segments"
    plain = tmp_path / "plain.rrd"
    assert runner.invoke(app, ["review", str(sessions[0]), "--out", str(plain)]).exit_code == 0
    assert "suggested/segments" not in read_rrd(plain)


def test_the_pad_walks_and_spreads_over_the_real_suggestions(sessions, tmp_path):
    import shutil

    path = Path(shutil.copytree(sessions[0], tmp_path / sessions[0].name))
    session, windows, found = _suggested(path)
    viewer = ScriptedViewer()
    pad = Annotation(lambda: SessionLabels(path), session.session_id, viewer, "ana", found)
    first, second = found.segments[:2]
    assert pad.press("n").ok and (viewer.span.start_s, viewer.span.end_s) == (first.start_s, first.end_s)
    inside = [w.id for w in windows if w.end_s <= first.end_s]
    assert pad.press("2").line.startswith(
        f"tiles on selection {first.start_s:.2f}-{first.end_s:.2f} s: {len(inside)} window(s) w0-w{inside[-1]}"
    )
    across = [w.id for w in windows if w.start_s < first.end_s < w.end_s]
    nxt = pad.press("n")  # the windows across the first change wait: the next segment's labels make them mixed
    ahead = next(w for w in windows if w.start_s >= first.end_s and not any(w.start_s < c < w.end_s for c in found.change_points_s))
    assert nxt.line.startswith(f"next: w{ahead.id} ")
    segment = found.segment_at((ahead.start_s + ahead.end_s) / 2)
    assert (viewer.span.start_s, viewer.span.end_s) == (segment.start_s, segment.end_s)
    viewer.span, viewer.cursor = None, 30.0
    assert pad.press("5").ok  # leather on the window under the cursor ...
    spread = pad.press("s")  # ... spread over its segment
    assert spread.ok and spread.line.startswith(f"leather spread over {second.start_s:.2f}-{second.end_s:.2f} s")
    labels = pad.labels()
    assert {labels[i] for i, w in enumerate(windows) if second.start_s <= w.start_s and w.end_s <= second.end_s} == {"leather"}
    assert set(across) <= pad.mixed()  # between tiles and leather, overlapping both: done, never a label


def test_run_on_a_lab_install_names_the_extra_to_install(sessions, tmp_path):
    import subprocess
    import sys

    lab = "import sys; sys.modules['torch'] = None; from saeda_collect.cli.main import main; main()"  # as without [train]
    result = subprocess.run(
        [sys.executable, "-c", lab, "label", "suggest", str(sessions[0]), "--run", str(tmp_path / "run")], capture_output=True, text=True
    )
    assert result.returncode == 2 and result.stderr.strip().splitlines() == [
        "error: saeda label suggest --run (segment labels from a trained run) needs the trainer's packages (torch is not installed): pip install 'saeda[train]'"
    ]


def test_a_session_shorter_than_a_window_or_with_a_lost_sensor_still_gets_an_answer(tmp_path):
    from review_sessions import make_session

    short = runner.invoke(app, ["label", "suggest", str(make_session(tmp_path / "short", 4.0))])
    assert short.exit_code == 0 and short.output.splitlines()[-1] == "  check first: nothing (no change found)"
    assert ": 0 segment(s), 0 change point(s)" in short.output
    gap = make_session(tmp_path / "gap", 20.0, lidar_gap=(6.0, 9.0))  # bins without lidar frames take their neighbours'
    doc = json.loads(runner.invoke(app, ["label", "suggest", str(gap), "--json"]).output)["sessions"][0]
    assert doc["segments"][0]["start_s"] == compute_windows(Session(gap))[0].start_s and doc["segments"][-1]["end_s"] >= 19.0


def test_annotate_computes_the_suggestions_at_start_and_shows_their_lane(sessions, tmp_path, monkeypatch):
    import shutil

    import rerun as rr

    from saeda_collect.annotate import pad, start
    from saeda_collect.review import paths

    path = Path(shutil.copytree(sessions[0], tmp_path / sessions[0].name))
    out = tmp_path / "viewer.rrd"

    class RecordedLink(ScriptedViewer):  # the viewer's side of RerunViewerLink, written to a file
        def __init__(self, client, url, session_id):
            super().__init__()
            self.rec = rr.RecordingStream(paths.APP_ID, recording_id=session_id)
            self.rec.save(str(out))

        def send(self, log):
            super().send(log)
            log(self.rec)

        def close(self):
            self.rec.flush()
            self.rec.disconnect()

    started = []
    monkeypatch.setattr(start, "connect_viewer", lambda url: (None, "rerun+http://127.0.0.1:1/proxy"))
    monkeypatch.setattr(start, "RerunViewerLink", RecordedLink)
    monkeypatch.setattr(pad, "run_pad", started.append)
    result = runner.invoke(app, ["annotate", str(path), "--annotator", "ana"])
    assert result.exit_code == 0, result.output
    (annotation,) = started
    assert annotation.suggestions.change_points_s == _suggested(path)[2].change_points_s and len(annotation.suggestions.segments) == 3
    assert read_rrd(out)["suggested/segments"].values("StateChange:state") == ["segment 1", "segment 2", "segment 3", ""]
