"""Faults of the machine, not of the input: a read-only folder and a full disk are one line, and leave nothing partial.

The read-only folder is a read-only bind mount and the full disk a 1 MiB tmpfs, both
real (root in a container may mount them); without root, chmod makes the folder
read-only instead.
"""

from __future__ import annotations

import pytest
from cli_checks import refused
from dataset_helpers import build_dataset, make_session
from fault_fixtures import FILLER, full_disk, readonly, small_disk  # noqa: F401 - fixtures
from typer.testing import CliRunner

from saeda_collect.cli.main import app
from saeda_collect.dataset.reader import open_version
from saeda_collect.labels.session_store import SessionLabels
from saeda_collect.session.layout import ARRAYS

pytestmark = pytest.mark.slow  # module fixtures train or start processes: not in the fast lane

runner = CliRunner()


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("faults")
    ds, sessions = build_dataset(root, ["tiles", "leather"], 20.0)
    return ds, sessions


def one_line_error(*args) -> str:
    return refused(list(args))


@pytest.mark.parametrize(
    "command",
    [
        lambda ds, sessions, out: ["review", sessions[0], "--out", out / "x.rrd"],
        lambda ds, sessions, out: ["dataset", "pack", f"{ds}@1.0.0", "--out", out / "x.zarr.zip"],
        lambda ds, sessions, out: ["dataset", "export", f"{ds}@1.0.0", "--out", out / "x.h5"],
    ],
    ids=["review", "pack", "export"],
)
def test_writing_into_a_read_only_folder_is_one_line(dataset, readonly, command):
    ds, sessions = dataset
    _, seal = readonly
    folder = seal()
    output = one_line_error(*command(ds, sessions, folder))
    assert str(folder) in output and not list(folder.iterdir())


def test_labelling_a_session_on_a_read_only_folder_is_one_line_and_changes_nothing(readonly):
    source, seal = readonly
    session = make_session(source, "tiles", 20.0)
    folder = seal()
    sealed = folder / session.name
    before = SessionLabels(sealed).state(SessionLabels(sealed).session_ids()[0])
    one_line_error("label", "set", sealed, "--window", 1, "--label", "leather", "--annotator", "ana")
    assert SessionLabels(sealed).state(SessionLabels(sealed).session_ids()[0]) == before


@pytest.mark.parametrize(
    "command",
    [
        lambda ds, sessions, out: ["review", sessions[0], "--out", out / "x.rrd"],
        lambda ds, sessions, out: ["dataset", "pack", f"{ds}@1.0.0", "--out", out / "x.zarr.zip"],
    ],
    ids=["review", "pack"],
)
def test_a_full_disk_is_one_line_and_leaves_no_partial_file(dataset, full_disk, command):
    ds, sessions = dataset
    output = one_line_error(*command(ds, sessions, full_disk))
    assert any(reason in output for reason in ("No space left on device", "check the free space", "MB free"))
    assert [p.name for p in full_disk.iterdir()] == [FILLER]  # neither the output nor its temporary file


def test_a_dataset_in_a_read_only_folder_is_one_line(dataset, readonly, tmp_path):
    """Icechunk panicked with 206 lines creating a repository on a read-only folder."""
    ds, _ = dataset
    export = tmp_path / "x.h5"
    assert runner.invoke(app, ["dataset", "export", f"{ds}@1.0.0", "--out", str(export)]).exit_code == 0
    _, seal = readonly
    folder = seal()
    assert "not writable" in one_line_error("dataset", "init", folder / "new", "--task", "floor")
    assert "not writable" in one_line_error("dataset", "import", export, folder / "copy")


def test_an_export_that_cannot_fit_is_refused_before_writing(dataset, full_disk):
    """HDF5 cannot recover from a full disk mid-write (the process crashed at exit), so
    export checks the free space for the uncompressed arrays first."""
    ds, _ = dataset
    output = one_line_error("dataset", "export", f"{ds}@1.0.0", "--out", full_disk / "x.h5")
    assert "the export needs up to" in output and "MB free" in output
    assert [p.name for p in full_disk.iterdir()] == [FILLER]


def test_an_export_whose_hdf5_records_would_not_fit_is_refused_before_writing(dataset, small_disk):
    """Room for the arrays but not for HDF5's own records: the export passed the check, the
    disk filled mid-write and the process died (a 56-line RuntimeError, then SIGSEGV). The
    check counts HDF5's records; where they fit, the export completes."""
    ds, _ = dataset
    folder, leave = small_disk
    version = open_version(f"{ds}@1.0.0")
    arrays = sum(version.array(s, sensor, name).nbytes for s in version.sessions() for sensor in ("lidar", "radar") for name in ARRAYS)
    leave(arrays + 8192)
    output = one_line_error("dataset", "export", f"{ds}@1.0.0", "--out", folder / "x.h5")
    assert "the export needs up to" in output and "HDF5" in output and "MB free" in output
    assert [p.name for p in folder.iterdir()] == [FILLER]
    need = float(output.split("needs up to ")[1].split(" MB")[0]) * 1e6
    leave(int(need) + 16384)
    result = runner.invoke(app, ["dataset", "export", f"{ds}@1.0.0", "--out", str(folder / "x.h5")])
    assert result.exit_code == 0, result.output
    assert (folder / "x.h5").stat().st_size < need  # the estimate holds the file it was made for
