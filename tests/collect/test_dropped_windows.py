"""Windows dropped at block boundaries are counted by add, tag and diff, and flagged by label set."""

from __future__ import annotations

import re

import pytest
from dataset_helpers import build_dataset, make_session
from typer.testing import CliRunner

from saeda_collect.cli.main import app
from saeda_collect.dataset import open_version
from saeda_collect.dataset.dropped import dropped_windows

runner = CliRunner()


def run(*args) -> str:
    result = runner.invoke(app, [str(a) for a in args])
    assert result.exit_code == 0, result.output
    return result.output


@pytest.mark.slow
def test_dropped_windows_are_said_by_add_tag_label_set_and_diff(tmp_path):
    ds, sessions = build_dataset(tmp_path, ["tiles", "leather"], 30.0, tag=None)  # one session a class: time blocks
    extra = make_session(tmp_path / "more", "wooden_floor", 30.0, seed=7)
    added = run("dataset", "add", ds, extra)
    head = dropped_windows(open_version(str(ds)))
    assert head.dropped and f"{len(head.dropped)} of {head.total} windows dropped at block boundaries" in added
    assert (
        run("dataset", "tag", ds, "1.0.0", "-m", "three surfaces")
        .splitlines()[-1]
        .startswith(f"{len(head.dropped)} of {head.total} windows dropped")
    )

    sid, window = head.dropped[0]
    labelled = run("label", "set", ds, "--session", sid, "--window", window, "--label", "thick_carpet", "--annotator", "ana")
    assert re.search(rf"{sid} window {window}: \w+ -> thick_carpet \(dropped at a block boundary: in no split", labelled)
    kept = next(
        (s, w) for s in open_version(str(ds)).sessions() for w, split in enumerate(open_version(str(ds)).splits(s)) if split == "train"
    )
    plain = run("label", "set", ds, "--session", kept[0], "--window", kept[1], "--label", "thick_carpet", "--annotator", "ana")
    assert "dropped" not in plain

    run("dataset", "tag", ds, "1.1.0", "-m", "relabelled")
    diff = run("dataset", "diff", f"{ds}@1.0.0", f"{ds}@1.1.0")
    assert f"relabelled among them: {sid} window {window}" in " ".join(diff.split())
