"""The stored documents are typed records (saeda_collect/records, and a run folder's config.json
in saeda_model/run_config.py): parsed once, written back as read, and read nowhere else by key."""

from __future__ import annotations

import ast
import copy
import json
import shutil
from pathlib import Path

import pytest
import zarr

from saeda_collect.errors import ConfigError, DatasetError
from saeda_collect.records.dataset import DatasetRecord, SessionGroup, WindowParams
from saeda_collect.records.session import SessionRecord

ROOT = Path(__file__).parent.parent
PACKAGES = [ROOT / "saeda_collect", ROOT / "saeda_model"]
RECORDS = ROOT / "saeda_collect" / "records"
RUN_RECORD = ROOT / "saeda_model" / "run_config.py"
GOLDEN = Path(__file__).parent / "golden" / "main-2026-12-24"
# Keys that only the session and dataset documents use (no CLI output, table column or
# config shares them), so a subscript by one of them anywhere else reads a stored document
# by hand. Keys shared with other dicts ("label", "status", "frames", ...) cannot be told
# apart by a scan; `test_stored_attributes_are_read_only_by_a_record` covers those documents.
DOCUMENT_KEYS = frozenset(
    {
        "added_at",
        "capture_stats",
        "chunk_hashes",
        "coverage",
        "created_at",
        "firmware",
        "n_frames",
        "n_invalid",
        "n_pixels",
        "n_windows",
        "planned_duration_s",
        "q01",
        "q50",
        "q99",
        "reasons",
        "saeda_version",
        "serial",
        "session",
        "spans",
        "split_params",
        "stamp_point",
        "start_iso",
        "start_monotonic_ns",
        "start_unix_ns",
        "stats_key",
        "stop_monotonic_ns",
        "units",
        # a run folder's config.json
        "hyper_parameters",
        "labelled_per_class_drawn",
        "labelled_per_class_requested",
        "labelled_windows",
        "method_class",
        "train_sessions",
        "world_size",
    }
)
PARSERS = {"from_json", "from_dict"}
# Where zarr or HDF5 attributes are read without a parse in the same statement, and why.
UNPARSED_READS = {
    ("saeda_collect/dataset/hdf5.py", "_json_attr"),  # returns the JSON that SessionGroup / DatasetRecord.from_json parse
    ("saeda_collect/dataset/add.py", "_upload"),  # copies a sensor group's attributes verbatim into the dataset
}


def _modules() -> list[Path]:
    return [p for package in PACKAGES for p in sorted(package.rglob("*.py")) if RECORDS not in p.parents and p != RUN_RECORD]


def _key(node: ast.AST) -> str | None:
    """The constant key of `doc["key"]` or `doc.get("key", ...)`."""
    if isinstance(node, ast.Subscript) and isinstance(node.slice, ast.Constant) and isinstance(node.slice.value, str):
        return node.slice.value
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr in ("get", "pop", "setdefault"):
        if node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str):
            return node.args[0].value
    return None


def test_no_stored_document_is_subscripted_outside_the_records() -> None:
    found = [
        f"{p.relative_to(ROOT)}:{node.lineno} [{_key(node)!r}]"
        for p in _modules()
        for node in ast.walk(ast.parse(p.read_text()))
        if _key(node) in DOCUMENT_KEYS
    ]
    assert found == []


def _own_parts(statement: ast.stmt) -> list[ast.AST]:
    """A statement without the statements nested in it (those are checked on their own):
    a compound statement's header (an if's test, a for's iterable, a with's items)."""
    if isinstance(statement, ast.If | ast.While):
        return [statement.test]
    if isinstance(statement, ast.For | ast.AsyncFor):
        return [statement.target, statement.iter]
    if isinstance(statement, ast.With | ast.AsyncWith):
        return list(statement.items)
    if isinstance(statement, ast.Try):
        return []
    return [statement]


def _unparsed_attribute_reads(path: Path) -> list[str]:
    """Reads of `.attrs` (not `.attrs.put`) in a statement that calls no record parser."""
    tree = ast.parse(path.read_text())
    out = []
    for function in [n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef)]:
        if (str(path.relative_to(ROOT)), function.name) in UNPARSED_READS:
            continue
        for statement in [
            n for n in ast.walk(function) if isinstance(n, ast.stmt) and not isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef)
        ]:
            nodes = [n for part in _own_parts(statement) for n in ast.walk(part)]
            reads = [n for n in nodes if isinstance(n, ast.Attribute) and n.attr == "attrs" and isinstance(n.ctx, ast.Load)]
            puts = {id(n.value) for n in nodes if isinstance(n, ast.Attribute) and n.attr == "put"}
            targets = {id(t.value) for n in nodes if isinstance(n, ast.Assign) for t in n.targets if isinstance(t, ast.Subscript)}
            parsed = any(isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute) and n.func.attr in PARSERS for n in nodes)
            out += [f"{path.relative_to(ROOT)}:{r.lineno}" for r in reads if id(r) not in puts | targets and not parsed]
    return out


def test_stored_attributes_are_read_only_by_a_record() -> None:
    assert [line for p in _modules() for line in _unparsed_attribute_reads(p)] == []


@pytest.mark.parametrize(
    ("value", "said"),
    [
        ([4.0], "expected a dict"),
        ({"length_s": 4.0}, "lack stride_s"),
        ({"length_s": -5, "stride_s": 2, "min_coverage": 0.9}, "length_s -5"),
    ],
)
@pytest.mark.parametrize("error", [ConfigError, DatasetError])
def test_stored_window_parameters_are_refused_naming_their_field_once(value, said, error) -> None:
    with pytest.raises(error) as refused:
        WindowParams.parse(value, "dataset.window_params", error)
    assert str(refused.value).count("dataset.window_params") == 1 and said in str(refused.value), refused.value


def _attributes(path: Path) -> dict:
    return json.loads((path / "zarr.json").read_text())["attributes"]


def test_a_session_document_written_by_main_writes_back_unchanged() -> None:
    doc = _attributes(GOLDEN / "session")
    record = SessionRecord.from_json(copy.deepcopy(doc), "golden session", DatasetError)
    assert record.to_json() == doc
    assert record.sensors["lidar"].invalid_min == 65300 and record.sensor_stats("radar").frames > 0


@pytest.fixture
def golden_dataset(tmp_path: Path) -> zarr.Group:
    from saeda_collect.dataset.repo import open_snapshot

    return open_snapshot(str(shutil.copytree(GOLDEN / "dataset", tmp_path / "dataset")), "1.0.0")[0]


def test_dataset_documents_written_by_main_write_back_unchanged(golden_dataset: zarr.Group) -> None:
    root_doc = dict(golden_dataset.attrs)
    assert DatasetRecord.from_json(copy.deepcopy(root_doc), "golden").to_json() == root_doc
    for sid in root_doc["sessions"]:
        group_doc = dict(golden_dataset[f"sessions/{sid}"].attrs)
        assert SessionGroup.from_json(copy.deepcopy(group_doc), f"golden {sid}").to_json() == group_doc


def test_a_session_group_whose_splits_do_not_match_its_windows_is_refused(golden_dataset: zarr.Group) -> None:
    sid = next(iter(dict(golden_dataset.attrs)["sessions"]))
    doc = dict(golden_dataset[f"sessions/{sid}"].attrs)
    doc["windows"] = doc["windows"] * 2  # a crafted pack: one split for two windows
    with pytest.raises(DatasetError, match=r"windows and splits: 2 windows, 1 splits; one per window expected"):
        SessionGroup.from_json(doc, "crafted")


@pytest.mark.train
def test_a_run_config_written_by_main_writes_back_unchanged() -> None:
    from saeda_model.run_config import RunConfig

    doc = json.loads((GOLDEN / "run" / "config.json").read_text())
    assert RunConfig.from_json(copy.deepcopy(doc), Path("golden")).to_json() == doc


@pytest.mark.train
def test_a_run_config_of_a_run_before_a_field_was_recorded_reads_and_writes_back_without_it() -> None:
    from saeda_model.run_config import RunConfig

    doc = json.loads((GOLDEN / "run" / "config.json").read_text())
    for key in ("world_size", "transform", "train_sessions", "labelled_per_class_requested", "labelled_per_class_drawn"):
        del doc[key]
    del doc["dataset"]["content_key"]
    record = RunConfig.from_json(copy.deepcopy(doc), Path("older"))
    assert (record.world_size, record.transform, record.train_sessions, record.budget, record.trained_on.content_key) == (None,) * 5
    assert record.to_json() == doc
