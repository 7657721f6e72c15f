"""saeda_collect.outputs: every form of a whole output shares one rule, checked here once."""

from __future__ import annotations

import pytest

from saeda_collect.errors import DiskError
from saeda_collect.outputs import whole_folder, write_file, written_whole


def test_each_form_renames_a_complete_output_into_place(tmp_path):
    write_file(tmp_path / "new" / "chunk", b"abc")  # its folder made on the way
    with written_whole(tmp_path / "file.txt") as tmp:
        tmp.write_text("whole")
    with whole_folder(tmp_path / "deep" / "run") as folder:
        assert folder.is_dir() and folder.name.startswith(".run.") and folder.name.endswith(".partial")
        (folder / "config.json").write_text("{}")
    assert (tmp_path / "new" / "chunk").read_bytes() == b"abc" and (tmp_path / "file.txt").read_text() == "whole"
    assert [p.name for p in (tmp_path / "deep" / "run").iterdir()] == ["config.json"]
    assert not list(tmp_path.rglob("*.partial"))


@pytest.mark.parametrize("form", [written_whole, whole_folder])
def test_a_failed_block_leaves_neither_the_output_nor_its_temporary(tmp_path, form):
    with pytest.raises(KeyError), form(tmp_path / "out") as tmp:
        (tmp / "x").mkdir(parents=True)
        raise KeyError("stopped")
    assert list(tmp_path.iterdir()) == []


def test_a_failed_write_of_bytes_leaves_nothing(tmp_path):
    with pytest.raises(TypeError):
        write_file(tmp_path / "chunk", "text, not bytes")  # type: ignore[arg-type]
    assert list(tmp_path.iterdir()) == []


def test_a_failed_rename_keeps_the_finished_output_and_says_where(tmp_path):
    (tmp_path / "run" / "other").mkdir(parents=True)  # a folder that is not empty: no rename onto it
    with pytest.raises(DiskError, match="could not be renamed there .* it is kept in .*/\\.run\\..*\\.partial"):
        with whole_folder(tmp_path / "run") as folder:
            (folder / "model.pt").write_bytes(b"hours of training")
    (kept,) = tmp_path.glob(".run.*.partial")
    assert (kept / "model.pt").read_bytes() == b"hours of training"


def test_a_folder_that_cannot_be_made_fails_before_the_work(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    with pytest.raises(DiskError, match="cannot create a folder in"), whole_folder(blocker / "run"):
        pytest.fail("the block ran")
