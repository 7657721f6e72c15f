"""Labelling a dataset's main branch: one commit per call, history kept, released by a new tag; in a folder and on S3."""

import pytest
from dataset_helpers import build_dataset
from typer.testing import CliRunner

from saeda_collect.cli.main import app
from saeda_collect.dataset import open_version, tag_version
from saeda_collect.dataset.labels import open_label_target
from saeda_collect.dataset.repo import open_repository
from saeda_collect.errors import LabelError
from saeda_collect.labels import LabelRequest, set_labels

runner = CliRunner()


def _commits(path):
    return len(list(open_repository(path).ancestry(branch="main")))


@pytest.mark.slow
def test_label_changes_commit_once_and_release_as_new_version(tmp_path, dataset_at):
    path, _ = build_dataset(tmp_path, ["tiles", "leather"], seconds=30, at=dataset_at("ds"))
    target = open_label_target(str(path))
    tiles = next(s for s in target.session_ids() if "tiles" in s)
    commits = _commits(path)
    requests = [
        LabelRequest("wet_tiles", session_id=tiles, window=2),
        LabelRequest("wet_tiles", session_id=tiles, start_s=15.0, end_s=23.0),
    ]
    changes = set_labels(target, requests, annotator="ana")
    assert [c.window for c in changes[tiles]] == [2, 5, 6]  # 15..20 s and 18..23 s
    assert _commits(path) == commits + 1  # one commit for the whole call

    with pytest.raises(LabelError):  # a bad row: nothing is committed
        set_labels(
            open_label_target(str(path)),
            [LabelRequest("wet_tiles", session_id=tiles, window=0), LabelRequest("lava", session_id=tiles, window=1)],
            "ana",
        )
    assert _commits(path) == commits + 1

    head = open_version(str(path))
    assert head.labels(tiles).label(2) == "wet_tiles" and head.labels(tiles).history[0].annotator == "ana"
    tag_version(path, "1.1.0", "wet tiles relabelled")
    old, new = open_version(f"{path}@1.0.0"), open_version(f"{path}@1.1.0")
    assert old.labels(tiles).label(2) == "tiles"  # a released version never changes
    assert new.labels(tiles).label(5) == "wet_tiles"
    assert old.record.splits == new.record.splits  # relabelling windows moves no window between splits

    result = runner.invoke(app, ["dataset", "diff", f"{path}@1.0.0", f"{path}@1.1.0"])
    assert result.exit_code == 0, result.output
    assert "label changes: 3" in result.output and "tiles -> wet_tiles by ana" in result.output
    assert "sessions added: -" in result.output

    with pytest.raises(LabelError, match="never rewritten"):
        open_label_target(f"{path}@1.0.0")


@pytest.mark.slow
def test_label_cli_on_dataset_then_tag(tmp_path, dataset_at):
    path, _ = build_dataset(tmp_path, ["leather"], seconds=15, at=dataset_at("ds"))
    sid = open_version(str(path)).sessions()[0]
    result = runner.invoke(
        app, ["label", "set", str(path), "--session", sid, "--window", "1", "--label", "wet_leather", "--annotator", "bob"]
    )
    assert result.exit_code == 0, result.output
    assert runner.invoke(app, ["dataset", "tag", str(path), "1.1.0", "-m", "relabel"]).exit_code == 0
    state = open_version(f"{path}@1.1.0").labels(sid)
    assert state.label(1) == "wet_leather" and state.history[-1].annotator == "bob"
    assert open_version(f"{path}@1.0.0").labels(sid).label(1) == "leather"


@pytest.mark.slow
def test_label_show_reads_a_released_version_and_a_pack_but_set_refuses_them(tmp_path, dataset_at):
    from dataset_helpers import build_dataset

    ds, _ = build_dataset(tmp_path, ["tiles", "leather"], 20.0, at=dataset_at("ds"))
    pack = tmp_path / "ds-1.0.0.zarr.zip"
    assert CliRunner().invoke(app, ["dataset", "pack", f"{ds}@1.0.0", "--out", str(pack)]).exit_code == 0
    head = CliRunner().invoke(app, ["label", "show", str(ds)])
    for target in (f"{ds}@1.0.0", str(pack)):
        shown = CliRunner().invoke(app, ["label", "show", target])
        assert shown.exit_code == 0, shown.output
        assert shown.output == head.output  # nothing relabelled since the tag: the same listing
        refused = CliRunner().invoke(app, ["label", "set", target, "--window", "0", "--label", "tiles"])
        assert refused.exit_code != 0 and "never rewritten" in refused.output
    missing = CliRunner().invoke(app, ["label", "show", f"{ds}@9.9.9"])
    assert missing.exit_code != 0 and "no version '9.9.9'" in missing.output
