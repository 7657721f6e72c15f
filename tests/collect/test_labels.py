"""The labels API: planning (validate all, apply none), pure apply, CSV rows, session storage."""

import copy
import hashlib
import json

import pytest
import zarr
from labelled_sessions import make_session

from saeda_collect.dataset.labels import open_label_target
from saeda_collect.errors import LabelError, SchemaError
from saeda_collect.labels import (
    LabelChange,
    LabelRequest,
    LabelState,
    SessionLabels,
    apply_changes,
    load_session_labels,
    plan_changes,
    read_label_csv,
    set_labels,
)
from saeda_collect.locks import LOCK_FILE
from saeda_collect.session.reader import Session
from saeda_collect.tasks import FLOOR
from saeda_collect.windows import Window, WindowParams


def _windows(n):
    return [Window(i, 3.0 * i, 3.0 * i + 5.0, {}, False, ()) for i in range(n)]


def _plan(requests, sessions=("a",), n=5):
    windows = {s: _windows(n) for s in sessions}
    states = {s: LabelState(default="tiles") for s in sessions}
    return plan_changes(FLOOR, windows, states, requests, "ann")


def test_plan_by_window_and_by_range():
    changes = _plan([LabelRequest("leather", window=0, note="n"), LabelRequest("wet_tiles", start_s=5.9, end_s=14.0)])
    got = [(c.window, c.old, c.new, c.annotator, c.note) for c in changes["a"]]
    assert got == [(0, "tiles", "leather", "ann", "n"), (2, "tiles", "wet_tiles", "ann", ""), (3, "tiles", "wet_tiles", "ann", "")]
    assert changes["a"][0].at.endswith("+00:00") and changes["a"][0].source == "command line"


def test_a_range_covering_everything_selects_every_window():
    assert [c.window for c in _plan([LabelRequest("leather", start_s=0, end_s=1000)])["a"]] == [0, 1, 2, 3, 4]


@pytest.mark.parametrize(
    "request_, message",
    [
        (LabelRequest("carpet", window=0, source="f.csv row 2"), "f.csv row 2: label 'carpet' is not in task 'floor'"),
        (LabelRequest("leather", window=5), "window 5 does not exist"),
        (LabelRequest("leather", start_s=30.0, end_s=40.0), "is outside session a, whose windows cover 0.0..17.0 s"),
        (LabelRequest("leather", start_s=2.9, end_s=7.5), "nearest is window 1 at 3.0..8.0 s"),
        (LabelRequest("leather", start_s=7.0, end_s=3.0), "needs a start below its end"),
        (LabelRequest("leather", start_s=3.0), "needs both a start and an end"),
        (LabelRequest("leather"), "give either a window id or a time range"),
        (LabelRequest("leather", window=1, start_s=3.0, end_s=8.0), "not both or neither"),
        (LabelRequest("leather", window=1, session_id="zz"), "unknown session id 'zz'"),
    ],
)
def test_bad_requests_name_their_source_and_value(request_, message):
    with pytest.raises(LabelError, match=message.replace(".", r"\.").replace("(", r"\(")):
        _plan([request_])


def test_two_rows_disagreeing_about_one_window_are_refused():
    rows = [LabelRequest("leather", window=2, source="x.csv row 2"), LabelRequest("tiles", start_s=6, end_s=11, source="x.csv row 3")]
    with pytest.raises(LabelError, match=r"x.csv row 3: window 2 of session a gets label 'tiles' here but 'leather' in x.csv row 2"):
        _plan(rows)
    # Agreeing rows are one change.
    assert len(_plan([LabelRequest("leather", window=2), LabelRequest("leather", start_s=6, end_s=11)])["a"]) == 1


def test_several_sessions_need_a_session_id_and_every_bad_row_is_counted():
    with pytest.raises(LabelError, match="no session id, and the target has 2 sessions"):
        _plan([LabelRequest("leather", window=0)], sessions=("a", "b"))
    with pytest.raises(LabelError, match=r"and 1 more bad rows; nothing was changed"):
        _plan([LabelRequest("nope", window=0), LabelRequest("leather", window=9), LabelRequest("leather", window=1)])
    changes = _plan([LabelRequest("leather", window=0, session_id="b")], sessions=("a", "b"))
    assert list(changes) == ["b"]


def test_no_change_where_the_label_is_already_set():
    assert _plan([LabelRequest("tiles", window=0)]) == {}


def test_apply_is_pure_and_history_accumulates():
    state = LabelState(default="tiles")
    first = [LabelChange("a", 1, "tiles", "leather", "ann", "2026-01-01T00:00:00+00:00", "", "command line")]
    second = [LabelChange("a", 1, "leather", "tiles", "bob", "2026-01-02T00:00:00+00:00", "oops", "command line")]
    one = apply_changes(state, first)
    two = apply_changes(one, second)
    assert state.overrides == {} and state.history == []
    assert one.label(1) == "leather" and one.label(0) == "tiles"
    assert two.overrides == {} and two.label(1) == "tiles"  # back to the capture label
    assert [c.annotator for c in two.history] == ["ann", "bob"]


def test_state_round_trips_and_is_validated():
    state = apply_changes(
        LabelState("tiles", window_params=WindowParams(4.0, 2.0, 0.8)),
        [LabelChange("s1", 3, "tiles", "leather", "ann", "2026-01-01T00:00:00+00:00", "n", "labels.csv row 2")],
    )
    doc = json.loads(json.dumps(state.to_dict()))
    assert doc["schema"] == "saeda.labels" and doc["overrides"] == {"3": "leather"}
    assert LabelState.from_dict(doc) == state
    bad = copy.deepcopy(doc)
    bad["overrides"] = {"three": "leather"}
    with pytest.raises(SchemaError, match="overrides"):
        LabelState.from_dict(bad, source="here")
    newer = dict(doc, schema_version="9.0")
    with pytest.raises(SchemaError, match="newer than this saeda reads"):
        LabelState.from_dict(newer)


def _csv(tmp_path, text, name="labels.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_csv_rows_become_requests(tmp_path):
    path = _csv(tmp_path, "session_id,window,start_s,end_s,label,note,annotator\ns1,3,,,leather,looked again,\n,,6,11.5,wet_tiles,,eve\n")
    first, second = read_label_csv(path)
    assert first == LabelRequest("leather", "s1", 3, None, None, "looked again", "labels.csv row 2", None)
    assert second == LabelRequest("wet_tiles", None, None, 6.0, 11.5, "", "labels.csv row 3", "eve")


@pytest.mark.parametrize(
    "text, message",
    [
        ("window,label\nx,leather\n", "labels.csv row 2: field window: 'x' is not of type 'integer'"),
        ("window,label,colour\n1,leather,red\n", "unknown column 'colour'"),
        ("window\n1\n", "no 'label' column"),
        ("", "empty file"),
        ("window,label\n", "no rows under the header"),
        ("window,label\n1,tiles\n2,leather,extra\n", "labels.csv row 3: more cells than the header"),
        ("start_s,label\n3,leather\n", "labels.csv row 2"),
        ("window,label\n1,\n", "labels.csv row 2: field \\(top level\\): 'label' is a required property"),
    ],
)
def test_bad_csv_files_name_the_row(tmp_path, text, message):
    with pytest.raises((LabelError, SchemaError), match=message):
        read_label_csv(_csv(tmp_path, text))


def test_missing_csv_file(tmp_path):
    with pytest.raises(LabelError, match="cannot read label file"):
        read_label_csv(tmp_path / "nope.csv")


def _digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_session_labels_are_stored_in_a_subgroup_only(tmp_path):
    path = make_session(tmp_path, 14.0)
    before = {p.relative_to(path): _digest(p) for p in path.rglob("*") if p.is_file()}
    target = open_label_target(str(path))
    assert isinstance(target, SessionLabels)
    sid = target.session_ids()[0]
    assert target.state(sid) == LabelState(default="tiles")
    set_labels(target, [LabelRequest("leather", window=1, note="wet patch")], "ann")
    after = {p.relative_to(path): _digest(p) for p in path.rglob("*") if p.is_file() and p.name != LOCK_FILE}
    assert {k for k in after if after[k] != before.get(k)} == {path.relative_to(path) / "labels" / "zarr.json"}
    state = load_session_labels(Session(path))
    assert state.overrides == {1: "leather"} and state.history[0].note == "wet patch"
    assert "labels" in zarr.open_group(str(path), mode="r").group_keys()


def test_a_tampered_store_is_refused_on_reading(tmp_path):
    path = make_session(tmp_path, 14.0)
    set_labels(open_label_target(str(path)), [LabelRequest("leather", window=1)], "ann")
    meta = path / "labels" / "zarr.json"
    doc = json.loads(meta.read_text())
    doc["attributes"]["overrides"]["1"] = ""
    meta.write_text(json.dumps(doc))
    with pytest.raises(SchemaError, match=r"labels: field overrides/1"):
        load_session_labels(Session(path))


def test_commit_refuses_when_someone_else_changed_the_labels(tmp_path):
    path = make_session(tmp_path, 14.0)
    mine = open_label_target(str(path))
    sid = mine.session_ids()[0]
    mine.state(sid)
    set_labels(open_label_target(str(path)), [LabelRequest("leather", window=1)], "other")
    with pytest.raises(LabelError, match="window 1 of .* was set to 'leather' by another writer meanwhile"):
        set_labels(mine, [LabelRequest("wet_tiles", window=1)], "me")
    assert load_session_labels(Session(path)).overrides == {1: "leather"}  # the conflicting call applied nothing


def test_a_change_to_another_window_is_rebased_onto_what_another_writer_committed(tmp_path):
    path = make_session(tmp_path, 14.0)
    mine = open_label_target(str(path))
    mine.state(mine.session_ids()[0])  # planned against the state before the other writer's commit
    set_labels(open_label_target(str(path)), [LabelRequest("leather", window=1)], "other")
    set_labels(mine, [LabelRequest("wet_tiles", window=2), LabelRequest("leather", window=1)], "me")
    state = load_session_labels(Session(path))
    assert state.overrides == {1: "leather", 2: "wet_tiles"} and [c.window for c in state.history] == [1, 2]


def test_targets_refuse_tags_and_missing_paths(tmp_path):
    with pytest.raises(LabelError, match="labels of a released version are never rewritten"):
        open_label_target(f"{tmp_path}/repo@1.0.0")
    with pytest.raises(LabelError, match="no such session folder"):
        open_label_target(str(tmp_path / "missing"))
