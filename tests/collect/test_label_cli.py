"""`saeda label ...` and `saeda session windows` through the CLI, on real session folders."""

import hashlib
import json

import pytest
from labelled_sessions import make_session
from typer.testing import CliRunner

from saeda_collect.cli import label, windows
from saeda_collect.cli.common import make_app


@pytest.fixture(scope="module")
def app():
    root = make_app("test")
    session_app = make_app("session")
    windows.register(session_app)
    root.add_typer(session_app, name="session")
    root.add_typer(label.app, name="label")
    return root


@pytest.fixture
def session(tmp_path):
    return make_session(tmp_path, 20.0, drop=("lidar", 7.0, 8.5))


def _run(app, *args):
    return CliRunner().invoke(app, [str(a) for a in args])


def _show(app, session):
    result = _run(app, "label", "show", session, "--json", "--history")
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)["sessions"][0]


def _labels_digest(session):
    meta = session / "labels" / "zarr.json"
    return hashlib.sha256(meta.read_bytes()).hexdigest() if meta.exists() else None


def test_set_by_window_then_range_keeps_history(app, session):
    first = _run(
        app, "label", "set", session, "--window", 1, "--window", 4, "--label", "leather", "--annotator", "ann", "--note", "wet patch"
    )
    assert first.exit_code == 0, first.output
    assert "window 1: tiles -> leather" in first.stdout and "2 window(s) relabelled" in first.stdout
    second = _run(app, "label", "set", session, "--from", 2.5, "--to", 11.0, "--label", "wet_tiles", "--annotator", "bob")
    assert second.exit_code == 0, second.output
    doc = _show(app, session)
    assert [w["label"] for w in doc["windows"]] == ["tiles", "wet_tiles", "wet_tiles", "tiles", "leather"]
    history = [(c["annotator"], c["window"], c["old"], c["new"], c["note"]) for c in doc["history"]]
    assert history == [
        ("ann", 1, "tiles", "leather", "wet patch"),
        ("ann", 4, "tiles", "leather", "wet patch"),
        ("bob", 1, "leather", "wet_tiles", ""),
        ("bob", 2, "tiles", "wet_tiles", ""),
    ]
    text = _run(app, "label", "show", session, "--history").stdout
    assert "bob  window 1: leather -> wet_tiles" in text and "(wet patch)" in text


@pytest.mark.parametrize(
    "args, message",
    [
        (["--window", 7, "--label", "leather"], "window 7 does not exist in session"),
        (["--window", 1, "--label", "lava"], "label 'lava' is not in task 'floor'"),
        (["--from", 40, "--to", 50, "--label", "leather"], "is outside session"),
        (["--from", 1, "--to", 4, "--label", "leather"], "the nearest is window 0 at 0.0..5.0 s"),
        (["--from", 1, "--label", "leather"], "give --window ID, or both --from S and --to S"),
        (["--window", 1, "--from", 1, "--to", 9, "--label", "leather"], "not both"),
        (["--window", 1, "--label", "leather", "--session", "other"], "unknown session id 'other'"),
    ],
)
@pytest.mark.slow
def test_bad_set_is_one_line_and_writes_nothing(app, session, args, message):
    result = _run(app, "label", "set", session, *args)
    assert result.exit_code == 2
    assert result.stderr.startswith("error: ") and message in result.stderr and result.stderr.count("\n") == 1
    assert _labels_digest(session) is None


def test_import_writes_nothing_unless_every_row_is_valid(app, session, tmp_path):
    _run(app, "label", "set", session, "--window", 0, "--label", "leather")
    before = _labels_digest(session)
    bad = tmp_path / "bad.csv"
    bad.write_text("window,start_s,end_s,label,note\n1,,,thin_carpet,ok row\n,6,11,wet_tiles,\n9,,,tiles,no such window\n")
    result = _run(app, "label", "import", bad, "--target", session)
    assert result.exit_code == 2 and "bad.csv row 4: window 9 does not exist" in result.stderr
    assert _labels_digest(session) == before
    good = tmp_path / "good.csv"
    good.write_text("window,start_s,end_s,label,note,annotator\n1,,,thin_carpet,ok row,\n,6,11,wet_tiles,,eve\n")
    result = _run(app, "label", "import", good, "--target", session, "--annotator", "ann")
    assert result.exit_code == 0, result.output
    doc = _show(app, session)
    assert [w["label"] for w in doc["windows"]][:3] == ["leather", "thin_carpet", "wet_tiles"]
    assert [(c["annotator"], c["source"]) for c in doc["history"][1:]] == [("ann", "good.csv row 2"), ("eve", "good.csv row 3")]


def test_import_refuses_a_schema_violation(app, session, tmp_path):
    bad = tmp_path / "types.csv"
    bad.write_text("window,label\none,leather\n")
    result = _run(app, "label", "import", bad, "--target", session)
    assert result.exit_code == 2 and "types.csv row 2: field window" in result.stderr
    assert _labels_digest(session) is None


def test_tagged_target_is_refused(app, session):
    result = _run(app, "label", "set", f"{session}@1.0.0", "--window", 1, "--label", "leather")
    assert result.exit_code == 2 and "never rewritten" in result.stderr


def test_session_windows_lists_quality_and_current_label(app, session):
    _run(app, "label", "set", session, "--window", 3, "--label", "thick_carpet")
    result = _run(app, "session", "windows", session, "--json")
    assert result.exit_code == 0, result.output
    doc = json.loads(result.stdout)
    rows = doc["windows"]
    assert [r["label"] for r in rows] == ["tiles", "tiles", "tiles", "thick_carpet", "tiles"]
    assert [r["low_quality"] for r in rows] == [False, True, True, False, False]
    assert rows[2]["spans"]["lidar"]["coverage"] == pytest.approx(0.7, abs=0.02)
    table = _run(app, "session", "windows", session).stdout
    assert "thick_carpet" in table and "low: lidar coverage" in table
    other = _run(app, "session", "windows", session, "--length", 2, "--stride", 2, "--json")
    assert len(json.loads(other.stdout)["windows"]) == 9
    assert {r["label"] for r in json.loads(other.stdout)["windows"]} == {"?"}


def test_session_windows_of_a_short_session(app, tmp_path):
    result = _run(app, "session", "windows", make_session(tmp_path, 3.0))
    assert result.exit_code == 0 and "0 windows" in result.stdout


@pytest.mark.slow
def test_label_a_dataset_branch_by_session_id(app, tmp_path):
    from saeda_collect.dataset.add import add_sessions
    from saeda_collect.dataset.repo import init_dataset

    sessions = [make_session(tmp_path / "s", 14.0), make_session(tmp_path / "s", 14.0, label="leather")]
    init_dataset(tmp_path / "ds", "floor")
    add_sessions(tmp_path / "ds", sessions)
    missing = _run(app, "label", "set", tmp_path / "ds", "--window", 1, "--label", "wet_tiles")
    assert missing.exit_code == 2 and "give the session id" in missing.stderr
    sid = sessions[0].name
    done = _run(app, "label", "set", tmp_path / "ds", "--session", sid, "--window", 1, "--label", "wet_tiles")
    assert done.exit_code == 0, done.output
    shown = json.loads(_run(app, "label", "show", tmp_path / "ds", "--json").stdout)
    labels = {s["session_id"]: [w["label"] for w in s["windows"]] for s in shown["sessions"]}
    assert labels[sid] == ["tiles", "wet_tiles", "tiles"] and set(labels[sessions[1].name]) == {"leather"}


def test_label_import_help_lists_the_optional_columns(app):
    result = _run(app, "label", "import", "--help")
    assert result.exit_code == 0 and "session_id, note, annotator" in " ".join(result.output.split())
