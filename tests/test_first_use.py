"""What a newcomer tripped on, on the lab side (issue 20, part 4): each a test that failed before its fix."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import zarr

from cli_checks import refused
from model_datasets import make_session
from saeda_collect.dataset import add_sessions, init_dataset
from saeda_collect.session.repair import chunk_file


@pytest.fixture(scope="module")
def pristine(tmp_path_factory) -> Path:
    return make_session(tmp_path_factory.mktemp("sessions"), "tiles", 6.0, seed=1)


def damaged_copy(session: Path, to: Path, chunk: int = 1) -> Path:
    """A copy of `session` with one byte flipped in lidar/frames chunk `chunk`."""
    copy = Path(shutil.copytree(session, to))
    path = chunk_file(zarr.open_array(copy / "lidar" / "frames", mode="r"), copy / "lidar" / "frames", chunk)
    data = bytearray(path.read_bytes())
    data[20] ^= 0x01
    path.write_bytes(bytes(data))
    return copy


def test_a_damaged_copy_of_a_session_already_in_the_dataset_is_the_one_line_refusal(pristine, tmp_path):
    ds = tmp_path / "ds"
    init_dataset(ds, "floor")
    add_sessions(ds, [pristine])
    copy = damaged_copy(pristine, tmp_path / "copy")
    refused(["dataset", "add", ds, copy], [str(copy), "lidar/frames is damaged", "nothing was added"])


# Every chunk read but the damaged one's waits, so the damaged chunk fails while its
# siblings are still in flight on zarr's event loop: the race a real `add` loses now and
# then (2 of 5 runs of `saeda dataset add` printed "Task was destroyed"), made certain.
SLOW_SIBLINGS = """
import asyncio, sys
from zarr.storage import LocalStore
ds, session, damaged = sys.argv[1:4]
get = LocalStore.get
async def slow_get(self, key, *args, **kwargs):
    if "frames/c/" in key and not key.endswith(damaged):
        await asyncio.sleep(0.5)
    return await get(self, key, *args, **kwargs)
LocalStore.get = slow_get
sys.argv = ["saeda", "dataset", "add", ds, session]
from saeda_collect.cli.main import main
main()
"""


@pytest.mark.slow
def test_a_refused_damaged_session_leaves_no_task_pending_at_exit(pristine, tmp_path):
    ds = tmp_path / "ds"
    init_dataset(ds, "floor")
    copy = damaged_copy(pristine, tmp_path / "copy")
    proc = subprocess.run([sys.executable, "-c", SLOW_SIBLINGS, str(ds), str(copy), "lidar/frames/c/1/0/0"],
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "lidar/frames is damaged" in lines[0], proc.stderr[-3000:]


def test_init_makes_the_folders_above_a_new_dataset(tmp_path):
    """The README's `saeda dataset init datasets/floor` where `datasets/` does not exist yet,
    as `capture --out` makes its folder."""
    from typer.testing import CliRunner

    from saeda_collect.cli.main import app
    from saeda_collect.dataset import list_versions

    target = tmp_path / "lab" / "datasets" / "floor"
    result = CliRunner().invoke(app, ["dataset", "init", str(target), "--task", "floor"])
    assert result.exit_code == 0, result.output
    assert list_versions(target) == []
