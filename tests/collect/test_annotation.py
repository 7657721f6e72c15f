"""The annotation the label pad drives, against a scripted viewer: keys label what the
viewer selected (or the window under its cursor), through set_labels with history; bad
states are one status line with nothing written."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from saeda_collect.annotate.annotation import Annotation
from saeda_collect.annotate.scripted import ScriptedViewer
from saeda_collect.annotate.viewer_link import TimeRange
from saeda_collect.capture.run import simulated_capture_rig
from saeda_collect.capture.simulated import record_simulated
from saeda_collect.cli.main import app
from saeda_collect.labels import SessionLabels
from saeda_collect.labels.mixed import mixed_windows
from saeda_collect.simulation.route import Leg
from saeda_collect.suggestions import Segment, Suggestions

LEGS = (Leg("tiles", 20.0), Leg("thin_carpet", 17.0), Leg("wet_tiles", 14.0))  # changes at 20 and 37 s


@pytest.fixture(scope="module")
def route_session(tmp_path_factory) -> Path:
    rig = simulated_capture_rig("floor", None, seed=4, route=LEGS)
    return record_simulated(rig, tmp_path_factory.mktemp("route"), task="floor", label=None, duration_s=51.0).path


def _annotation(session: Path, viewer: ScriptedViewer, suggestions: Suggestions | None = None) -> Annotation:
    return Annotation(lambda: SessionLabels(session), SessionLabels(session).session.session_id, viewer, "ana", suggestions)


def _fresh(route_session: Path, tmp_path: Path) -> Path:
    """A copy of the route session, so each test labels its own."""
    import shutil

    return Path(shutil.copytree(route_session, tmp_path / route_session.name))


def _shown(session: Path) -> dict:
    doc = json.loads(CliRunner().invoke(app, ["label", "show", str(session), "--json"]).output)
    return doc["sessions"][0]


def test_a_class_key_labels_every_window_wholly_inside_the_selection(route_session, tmp_path):
    session, viewer = _fresh(route_session, tmp_path), ScriptedViewer()
    pad = _annotation(session, viewer)
    assert [k for k, _ in pad.legend()][:9] == ["1", "2", "3", "4", "5", "6", "7", "8", "s"]  # floor has 8 classes
    viewer.span = TimeRange(0.0, 20.0)
    outcome = pad.press("2")  # tiles, the task's second class
    assert outcome.ok and outcome.line.startswith("tiles on selection 0.00-20.00 s: 5 window(s) w0-w4 unlabelled -> tiles")
    shown = _shown(session)
    assert [w["label"] for w in shown["windows"][:6]] == ["tiles"] * 5 + [None]  # w5 (15-20 s) ends just past 20 s
    assert {c["annotator"] for c in shown["history"]} == {"ana"} and all(c["source"].startswith("label pad") for c in shown["history"])
    assert viewer.sent == 1  # the lanes and the panel logged again at once
    assert outcome.line.endswith(f"; {pad.left()} left")


def test_without_a_selection_a_class_key_labels_the_window_under_the_cursor(route_session, tmp_path):
    session, viewer = _fresh(route_session, tmp_path), ScriptedViewer()
    pad = _annotation(session, viewer)
    viewer.cursor = 26.5  # past w7 (21-26 s), inside w8 (24-29 s)
    outcome = pad.press("3")
    assert outcome.ok and "w8 unlabelled -> thin_carpet" in outcome.line
    assert [w["id"] for w in _shown(session)["windows"] if w["label"]] == [8]


def test_undo_puts_back_what_the_last_key_changed_as_new_history(route_session, tmp_path):
    session, viewer = _fresh(route_session, tmp_path), ScriptedViewer()
    pad = _annotation(session, viewer)
    viewer.span = TimeRange(0.0, 20.0)
    pad.press("2")
    viewer.span = TimeRange(3.0, 8.5)
    pad.press("5")  # w1 tiles -> leather
    assert pad.press("u").line.startswith("undo: 1 window(s) w1 leather -> tiles")
    assert pad.press("u").line.startswith("undo: 5 window(s) w0-w4 tiles -> unlabelled")
    assert pad.press("u").line == "nothing to undo"
    shown = _shown(session)
    assert all(w["label"] is None for w in shown["windows"]) and len(shown["history"]) == 5 + 1 + 1 + 5


def test_the_windows_across_a_change_are_mixed_and_need_no_label(route_session, tmp_path):
    session, viewer = _fresh(route_session, tmp_path), ScriptedViewer()
    pad = _annotation(session, viewer)
    for span, key in ((TimeRange(0, 20), "2"), (TimeRange(20, 37), "3"), (TimeRange(37, 51), "7")):
        viewer.span = span
        assert pad.press(key).ok
    labels = pad.labels()
    mixed = sorted(pad.mixed())
    assert mixed == [5, 6, 11, 12] and all(labels[i] is None for i in mixed)  # the two windows across each change
    assert pad.left() == 0
    assert pad.press("n").line.startswith("nothing needs attention")


def test_n_and_p_walk_the_unlabelled_windows_and_select_their_segment(route_session, tmp_path):
    session, viewer = _fresh(route_session, tmp_path), ScriptedViewer()
    segments = (Segment(0.0, 20.2), Segment(20.2, 36.9), Segment(36.9, 51.0))
    pad = _annotation(session, viewer, Suggestions("s", segments, check_order=(6, 12)))
    viewer.cursor = 0.0
    first = pad.press("n")
    assert first.ok and first.line.startswith("next: w0 (0.0-5.0 s, unlabelled), selected 0.0-20.2 s")
    assert viewer.shown[-1] == (TimeRange(0.002, 20.2), pytest.approx(2.502))  # from the first window: the first frames, 2 ms in
    assert pad.press("2").line.startswith("tiles on selection 0.00-20.20 s: 6 window(s) w0-w5")  # 15-20 lies inside 0-20.2
    # w6 (18-23 s) lies across the change at 20.2 s: it waits, the next segment's labels make it mixed
    assert pad.press("n").line.startswith("next: w7 (21.0-26.0 s, unlabelled), selected 20.2-36.9 s")
    assert pad.press("p").line.startswith("previous: w")  # wraps to the last unlabelled window
    viewer.cursor = 30.0
    assert pad.press("s").line.startswith("s: w") and not pad.press("s").ok  # no label under the cursor to spread
    viewer.span = None
    pad.press("3")  # the cursor window becomes thin_carpet ...
    spread = pad.press("s")  # ... and s spreads it over its segment
    assert spread.ok and spread.line.startswith("thin_carpet spread over 20.20-36.90 s")


def test_bad_states_are_one_line_and_write_nothing(route_session, tmp_path):
    session, viewer = _fresh(route_session, tmp_path), ScriptedViewer()
    pad = _annotation(session, viewer)
    viewer.span, viewer.timeline = TimeRange(0, 20), "lidar_frame"
    assert "on timeline 'lidar_frame', not 'session_time'" in pad.press("2").line
    viewer.timeline = "session_time"
    viewer.span = TimeRange(10.0, 13.0)
    holds_none = pad.press("2")
    assert not holds_none.ok and "no window lies wholly inside 10.0..13.0 s" in holds_none.line
    viewer.span = None
    viewer.cursor = 99.0
    assert "no window under the cursor at 99.00 s" in pad.press("2").line
    assert "not a key of the pad" in pad.press("x").line
    viewer.gone = True
    assert "does not answer" in pad.press("2").line
    assert _shown(session)["history"] == []


def test_another_writers_label_in_the_way_is_the_label_set_conflict(route_session, tmp_path):
    session, viewer = _fresh(route_session, tmp_path), ScriptedViewer()
    pad = _annotation(session, viewer)
    pad.labels()  # the pad has read the state
    other = CliRunner().invoke(app, ["label", "set", str(session), "--window", "2", "--label", "leather", "--annotator", "bo"])
    assert other.exit_code == 0, other.output
    viewer.span = TimeRange(0.0, 20.0)
    clash = pad.press("2")
    assert not clash.ok and "window 2" in clash.line and "another writer meanwhile" in clash.line
    assert [c["annotator"] for c in _shown(session)["history"]] == ["bo"]  # nothing of the pad's key was written
    again = pad.press("2")  # planned on the state as it is now: the annotator's selection, w2 included
    assert again.ok and "w0-w1 unlabelled -> tiles, w2 leather -> tiles" in again.line


def test_mixed_windows_lie_between_two_labels_and_overlap_them():
    from saeda_collect.windows import Window

    windows = [Window(i, 3.0 * i, 3.0 * i + 5.0, {}, False, ()) for i in range(10)]
    a, b, n = "tiles", "thin_carpet", None
    assert mixed_windows(windows, [a, a, n, b, b, b, b, b, b, b]) == {2}
    assert mixed_windows(windows, [a, a, n, n, b, b, b, b, b, b]) == {2, 3}
    assert mixed_windows(windows, [a, a, n, n, n, b, b, b, b, b]) == set()  # w3 overlaps neither: work left
    assert mixed_windows(windows, [a, a, n, a, a, n, n, n, n, n]) == set()  # the same label either side, and an open end
    assert mixed_windows(windows, [a, b, a, a, a, a, a, a, a, a]) == set()  # an annotator's single window is a label


@pytest.mark.slow
def test_a_dataset_records_the_policy_and_keeps_the_windows_across_a_change_as_pairs(route_session, tmp_path):
    from saeda_collect.dataset import add_sessions, init_dataset, open_version, tag_version
    from saeda_collect.dataset.labels import open_label_target

    path = tmp_path / "ds"
    init_dataset(path, "floor")
    add_sessions(path, [route_session])
    viewer = ScriptedViewer()
    pad = Annotation(lambda: open_label_target(str(path)), SessionLabels(route_session).session.session_id, viewer, "ana")
    for span, key in ((TimeRange(0, 20), "2"), (TimeRange(20, 37), "3"), (TimeRange(37, 51), "7")):
        viewer.span = span
        assert pad.press(key).ok
    tag_version(path, "1.0.0", "a labelled route")
    version = open_version(f"{path}@1.0.0")
    table = version.window_table(include_unlabelled=True)
    assert table["mixed"].tolist() == [i in (5, 6, 11, 12) for i in range(16)]
    assert not table[table["mixed"]]["labelled"].any() and set(table["split"]) == {"train"}  # pairs, never a label
    assert table[~table["mixed"]]["label"].tolist() == ["tiles"] * 5 + ["thin_carpet"] * 4 + ["wet_tiles"] * 3
    info = json.loads(CliRunner().invoke(app, ["dataset", "info", f"{path}@1.0.0", "--json"]).output)
    assert (info["label_policy"], info["mixed_windows"], info["unlabelled_windows"]) == ("mixed", 4, 4)
