"""verify finds a flipped byte (array and chunk); a process killed mid-add leaves the last commit intact."""

import os
import signal
import subprocess
import sys
import time

import pytest
from dataset_helpers import build_dataset, make_session
from typer.testing import CliRunner

from saeda_collect.cli.main import app
from saeda_collect.dataset import open_version
from saeda_collect.dataset.integrity import verify_root
from saeda_collect.dataset.repo import open_root

runner = CliRunner()


def test_verify_reports_flipped_byte_with_array_and_chunk(tmp_path):
    path, _ = build_dataset(tmp_path, ["tiles"], seconds=10)
    ok = runner.invoke(app, ["dataset", "verify", f"{path}@1.0.0"])
    assert ok.exit_code == 0, ok.output
    # The largest chunk objects are lidar frames (radar and stamp chunks are small enough to be inlined).
    chunk = max((path / "chunks").iterdir(), key=lambda p: p.stat().st_size)
    data = bytearray(chunk.read_bytes())
    data[len(data) // 2] ^= 0x01
    chunk.write_bytes(bytes(data))

    problems = verify_root(open_root(path, "1.0.0"), "ds")
    assert len(problems) == 1
    assert problems[0].array.endswith("/lidar/frames") and problems[0].chunk is not None
    bad = runner.invoke(app, ["dataset", "verify", f"{path}@1.0.0"])
    assert bad.exit_code == 2
    assert f"lidar/frames chunk {problems[0].chunk}" in bad.output


KILLED_ADD = """
import sys, time
from saeda_collect.dataset import add_sessions
def stall(n):
    open(sys.argv[3], "w").write(str(n))  # tell the parent we are half-way, then wait to be killed
    time.sleep(60)
class Stall:
    def task(self, description, total):
        return stall
add_sessions(sys.argv[1], [sys.argv[2]], progress=Stall())
"""


@pytest.mark.slow
def test_killed_add_leaves_previous_state(tmp_path):
    path, _ = build_dataset(tmp_path, ["tiles"], seconds=10, tag=None)
    before = open_version(str(path)).window_table()
    big = make_session(tmp_path / "more", "leather", 30, seed=5)
    marker = tmp_path / "half-way"
    chunks_before = len(list((path / "chunks").iterdir()))
    proc = subprocess.Popen([sys.executable, "-c", KILLED_ADD, str(path), str(big), str(marker)])
    try:
        deadline = time.monotonic() + 30
        while not marker.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert marker.exists(), "the add never started copying"
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    assert len(list((path / "chunks").iterdir())) > chunks_before  # it had written frames, uncommitted
    after = open_version(str(path))
    assert after.window_table().equals(before) and len(after.sessions()) == 1
    assert verify_root(open_root(path), "ds") == []
    result = runner.invoke(app, ["dataset", "add", str(path), str(big)])  # and the add can simply be rerun
    assert result.exit_code == 0 and len(open_version(str(path)).sessions()) == 2
