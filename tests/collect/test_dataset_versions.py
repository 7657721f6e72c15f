"""Datasets through the CLI: init, add (idempotent, task checked), tag (never rewritten), list, info; in a folder and on S3."""

import json

import pytest
import zarr
from dataset_helpers import make_session
from typer.testing import CliRunner

from saeda_collect.cli.main import app
from saeda_collect.dataset import open_version
from saeda_collect.dataset.repo import open_repository
from saeda_collect.errors import SchemaError

runner = CliRunner()


def _run(*args):
    return runner.invoke(app, [str(a) for a in args])


def _commits(path):
    return len(list(open_repository(path).ancestry(branch="main")))


@pytest.mark.slow
def test_init_add_tag_list_info(tmp_path, dataset_at):
    ds = dataset_at("ds")
    a, b = (make_session(tmp_path / "s", label, 20, seed=i) for i, label in enumerate(["tiles", "leather"]))
    assert _run("dataset", "init", ds, "--task", "floor").exit_code == 0
    result = _run("dataset", "add", ds, a, b)
    assert result.exit_code == 0, result.output
    assert result.output.count("added ") == 2
    commits = _commits(ds)

    again = _run("dataset", "add", ds, a)  # same session twice changes nothing
    assert again.exit_code == 0 and "skipped" in again.output
    assert _commits(ds) == commits

    sand = make_session(tmp_path / "s", "240", 10, task="sandpaper")
    refused = _run("dataset", "add", ds, sand)
    assert refused.exit_code == 2 and "sandpaper" in refused.output
    assert _commits(ds) == commits

    assert _run("dataset", "tag", ds, "1.0.0", "--message", "first").exit_code == 0
    rewrite = _run("dataset", "tag", ds, "1.0.0", "--message", "again")
    assert rewrite.exit_code == 2 and "never rewritten" in rewrite.output
    assert _run("dataset", "tag", ds, "1.0", "--message", "bad").exit_code == 2

    listed = json.loads(_run("dataset", "list", ds, "--json").output)
    assert [v["version"] for v in listed] == ["1.0.0"]
    assert listed[0]["message"] == "first" and listed[0]["at"]
    assert sum(listed[0]["windows"].values()) + listed[0]["dropped_windows"] == 2 * 5  # 20 s -> 5 windows each

    info = json.loads(_run("dataset", "info", f"{ds}@1.0.0", "--json").output)
    assert sorted(s["label"] for s in info["sessions"].values()) == ["leather", "tiles"]
    assert set(info["windows_per_class"]) == {"leather", "tiles"}
    assert info["stats"]["lidar"]["max"] < 65300  # invalid codes left out
    assert "1.0.0" in _run("dataset", "info", f"{ds}@1.0.0").output
    assert _run("dataset", "info", f"{ds}@9.9.9").exit_code == 2


@pytest.mark.slow
def test_provenance_and_newer_schema_refused(tmp_path, dataset_at):
    ds = dataset_at("ds")
    s = make_session(tmp_path / "s", "tiles", 10)
    assert _run("dataset", "init", ds, "--task", "floor").exit_code == 0
    assert _run("dataset", "add", ds, s).exit_code == 0
    v = open_version(str(ds))
    entry = v.record.sessions[v.sessions()[0]]
    assert entry.content_hash.startswith("sha256:") and entry.capture_stats["lidar"]["frames"] == 170
    assert v.record.window_params.to_dict() == {"length_s": 5.0, "stride_s": 3.0, "min_coverage": 0.9}
    assert v.record.saeda_version and v.record.schema_version == "1.1"

    session = open_repository(ds).writable_session("main")
    root = zarr.open_group(session.store, mode="r+")
    root.attrs["schema_version"] = "2.0"
    session.commit("from the future")
    try:
        open_version(str(ds))
        raise AssertionError("a newer major schema version must be refused")
    except SchemaError as err:
        assert "upgrade saeda" in str(err) and "2.0" in str(err)
