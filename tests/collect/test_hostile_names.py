"""Hostile names, notes and numbers (issue 11): each is refused in one line, never a traceback.

Tags and session ids must match their whole pattern (Python's `$` also matches before
a trailing newline), names and notes hold no control characters (a newline forges a
line of history, an escape code drives the terminal), window parameters stay bounded.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import h5py
import pytest
from cli_checks import refused
from dataset_helpers import build_dataset, make_session
from typer.testing import CliRunner

from saeda_collect.cli.main import app
from saeda_collect.dataset import init_dataset, layout, list_versions
from saeda_collect.dataset.hdf5 import ROOT_ATTR
from saeda_collect.errors import ConfigError, SaedaError, SchemaError
from saeda_collect.labels import LabelState, load_session_labels
from saeda_collect.session.reader import Session
from saeda_collect.validation import load_schema
from saeda_collect.windows import WindowParams

pytestmark = pytest.mark.slow  # module fixtures train or start processes: not in the fast lane

runner = CliRunner()
SCHEMAS = ("rig", "session", "labels", "dataset")


@pytest.fixture(scope="module")
def session(tmp_path_factory) -> Path:
    return make_session(tmp_path_factory.mktemp("session"), "tiles", 12.0)


@pytest.fixture
def empty_dataset(tmp_path) -> Path:
    init_dataset(tmp_path / "ds", "floor")
    return tmp_path / "ds"


# 1. Full-match patterns; bounded tags.


def _patterns(node: Any) -> list[str]:
    if isinstance(node, dict):
        own = [node["pattern"]] if isinstance(node.get("pattern"), str) else []
        return own + [p for v in node.values() for p in _patterns(v)]
    return [p for v in node for p in _patterns(v)] if isinstance(node, list) else []


@pytest.mark.parametrize("name", SCHEMAS)
def test_every_schema_pattern_matches_the_whole_string(name):
    patterns = _patterns(load_schema(name))
    assert patterns
    for pattern in patterns:
        # jsonschema searches; "$" alone lets a trailing newline through (Python's `$`).
        assert pattern.startswith("^") and pattern.endswith("$(?!\\n)"), pattern


@pytest.mark.parametrize("text", ["1.0", "1.0\n"])
def test_a_schema_version_with_a_newline_is_refused(text):
    pattern = load_schema("session")["properties"]["schema_version"]["pattern"]
    assert bool(re.search(pattern, text)) == (text == "1.0")


def test_a_tag_ending_in_a_newline_is_refused(empty_dataset):
    refused(["dataset", "tag", empty_dataset, "2.0.0\n", "-m", "x"], ["version", "'2.0.0\\n'"])
    assert list_versions(empty_dataset) == []


def test_a_5000_character_tag_is_refused_in_one_line(empty_dataset):
    out = refused(["dataset", "tag", empty_dataset, "1." + "0" * 4996 + ".0", "-m", "x"], ["version", "5000 characters", "128"])
    assert len(out) < 300


# 2. No control characters in names and notes.


def test_a_newline_in_a_csv_annotator_is_refused(session, tmp_path):
    csv = tmp_path / "labels.csv"
    csv.write_text('window,label,annotator\n0,leather,"eve\n2026-01-01T00:00:00+00:00  mallory"\n')
    refused(["label", "import", csv, "--target", session], ["labels.csv row 2", "annotator", "'\\n'"])
    assert load_session_labels(Session(session)).history == []


def test_a_label_csv_header_naming_a_column_twice_is_refused(session, tmp_path):
    csv = tmp_path / "labels.csv"
    csv.write_text("window,label,label\n0,leather,tiles\n")  # the last cell would have won
    refused(["label", "import", csv, "--target", session], ["labels.csv", "'label'", "twice"])
    assert load_session_labels(Session(session)).history == []


@pytest.mark.parametrize(
    ("option", "value", "field", "char"),
    [
        ("--note", "\x1b[31mred", "note", "'\\x1b'"),
        ("--annotator", "eve\nmallory", "annotator", "'\\n'"),
        ("--label", "tiles\x07", "label", "'\\x07'"),
        ("--note", "csi \x9b2J", "note", "'\\x9b'"),
        # Invisible and reordering characters (issue 20 part 5): Unicode categories Zl, Cf, Co.
        ("--note", "puddle\u2028forged line", "note", "'\\u2028'"),
        ("--annotator", "ann\u202egpj.exe", "annotator", "'\\u202e'"),
        ("--annotator", "a\u200bnn", "annotator", "'\\u200b'"),
        ("--label", "tiles\u200b", "label", "'\\u200b'"),
        ("--annotator", "\ufeffann", "annotator", "'\\ufeff'"),
        ("--note", "private \ue000 use", "note", "'\\ue000'"),
    ],
)
def test_control_characters_given_on_the_command_line_are_refused(session, option, value, field, char):
    args = {"--label": "leather", "--annotator": "ann", "--note": "", option: value}
    refused(["label", "set", session, "--window", 0, *[x for kv in args.items() for x in kv]], ["command line", field, char])
    assert load_session_labels(Session(session)).history == []


def test_a_tag_message_with_an_escape_code_is_refused(empty_dataset):
    refused(["dataset", "tag", empty_dataset, "1.0.0", "-m", "ok\x1b]0;owned\x07"], ["message", "'\\x1b'"])


def test_stored_history_with_a_forged_line_is_refused(session):
    doc = load_session_labels(Session(session)).to_dict()
    doc["history"] = [
        {
            "session_id": Session(session).session_id,
            "window": 0,
            "old": "tiles",
            "new": "leather",
            "annotator": "eve\nforged",
            "at": "2026-01-01T00:00:00+00:00",
            "note": "",
            "source": "command line",
        }
    ]
    with pytest.raises(SchemaError, match="annotator"):
        LabelState.from_dict(doc)


# 3. Bounded window parameters.


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"length_s": 1e-9, "stride_s": 1e-9}, "length_s"),
        ({"stride_s": 1e-9}, "stride_s"),
        ({"length_s": 86400.0}, "length_s"),
        ({"stride_s": 7200.0}, "stride_s"),
        ({"length_s": math.nan}, "length_s"),
        ({"stride_s": math.inf}, "stride_s"),
        ({"min_coverage": math.nan}, "min_coverage"),
        ({"length_s": "5"}, "length_s"),
    ],
)
def test_window_parameters_out_of_bounds_are_refused(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        WindowParams(**kwargs)


@pytest.mark.parametrize(
    ("d", "field"),
    [
        ({"length_s": "abc", "stride_s": 3.0, "min_coverage": 0.9}, "length_s"),
        ({"length_s": 5.0, "min_coverage": 0.9}, "stride_s"),
        ({"length_s": 5.0, "stride_s": [3.0], "min_coverage": 0.9}, "stride_s"),
        ({"length_s": 5.0, "stride_s": 1e-6, "min_coverage": 0.9}, "stride_s"),
    ],
)
def test_window_parameters_read_from_a_file_are_checked(d, field):
    with pytest.raises(ConfigError, match=field):
        WindowParams.from_dict(d)


def test_sane_window_parameters_still_pass():
    assert WindowParams.from_dict({"length_s": 0.1, "stride_s": 0.05, "min_coverage": 0}) == WindowParams(0.1, 0.05, 0.0)
    assert WindowParams(3600, 3600, 1).length_s == 3600


def test_dataset_init_with_a_nanosecond_window_is_refused(tmp_path):
    refused(["dataset", "init", tmp_path / "ds", "--task", "floor", "--length", "1e-9", "--stride", "1e-9"], ["length_s", "1e-09"])
    assert not (tmp_path / "ds").exists()


def test_session_windows_with_a_nanosecond_stride_is_refused(session):
    refused(["session", "windows", session, "--stride", "1e-9"], ["stride_s", "1e-09"])


# 4. Session ids are plain names.

BAD_IDS = [".", "..", "", "a/b", "a\\b", "..\\up", "ok\x1bid", "id\n", "-leading-dash", "x" * 200]


def _set_session_id(session: Path, session_id: str) -> None:
    meta = session / "zarr.json"
    doc = json.loads(meta.read_text())
    doc["attributes"]["session_id"] = session_id
    meta.write_text(json.dumps(doc))


@pytest.mark.parametrize("session_id", BAD_IDS)
def test_dataset_add_refuses_a_session_whose_id_is_not_a_plain_name(tmp_path, empty_dataset, session_id):
    crafted = make_session(tmp_path / "sessions", "tiles", 6.0)
    _set_session_id(crafted, session_id)
    refused(["dataset", "add", empty_dataset, crafted], ["session_id"])


@pytest.mark.parametrize("session_id", BAD_IDS)
def test_a_session_group_is_only_made_for_a_plain_name(session_id):
    with pytest.raises(SaedaError, match="session id"):
        layout.session_group(session_id)


def test_session_ids_made_by_the_writer_are_plain_names(session):
    sid = Session(session).session_id
    assert layout.session_group(sid) == f"sessions/{sid}"


@pytest.fixture(scope="module")
def export(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("export")
    path, _ = build_dataset(root, ["tiles", "leather", "tiles", "leather"], 12.0)
    out = root / "ds.h5"
    assert runner.invoke(app, ["dataset", "export", f"{path}@1.0.0", "--out", str(out)]).exit_code == 0
    return out


@pytest.mark.parametrize("session_id", ["..", "."])
def test_hdf5_import_refuses_a_session_id_that_is_not_a_plain_name(export, tmp_path, session_id):
    crafted = tmp_path / "crafted.h5"
    crafted.write_bytes(export.read_bytes())
    with h5py.File(crafted, "r+") as f:
        doc = json.loads(f.attrs[ROOT_ATTR])
        first = sorted(doc["sessions"])[0]
        doc["sessions"][session_id] = doc["sessions"].pop(first)
        f.attrs[ROOT_ATTR] = json.dumps(doc)
    refused(["dataset", "import", crafted, tmp_path / "ds"], ["sessions", repr(session_id)])
