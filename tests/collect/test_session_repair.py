"""Kill, interrupt and damage real capture processes and sessions; repair and verify them."""

import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import zarr
from capture_fakes import killed_session
from typer.testing import CliRunner

from saeda_collect.cli.main import app
from saeda_collect.session.layout import chunk_length
from saeda_collect.session.reader import Session
from saeda_collect.session.repair import repair
from saeda_collect.session.verify import verify

runner = CliRunner()
SAEDA = [sys.executable, "-c", "from saeda_collect.cli.main import app; app()"]


def _start_capture(out: Path, duration_s: float) -> subprocess.Popen:
    """A real `saeda capture --simulate` process (stdout is a pipe: no live display)."""
    args = ["capture", "--simulate", "--task", "floor", "--label", "wet_tiles", "--duration", str(duration_s), "--out", str(out)]
    return subprocess.Popen([*SAEDA, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_chunk(out: Path, proc: subprocess.Popen, index: int = 0, timeout_s: float = 30.0) -> tuple[Path, int]:
    """The session folder, once chunk `index` of both sensors is on disk, and the time
    (monotonic ns) it was seen there; the timeout only bounds a capture that hangs."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        found = [p for p in out.iterdir() if p.is_dir()] if out.exists() else []
        if found and all((found[0] / s / "stamps_ns" / "c" / str(index)).is_file() for s in ("radar", "lidar")):
            return found[0], time.monotonic_ns()
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.02)
    raise AssertionError(f"capture wrote no chunk {index} within {timeout_s:g} s")


KILL_AFTER_S = 1.5  # after chunk 1 is seen: past the next flush, mid-second, a flush may be in progress


@pytest.mark.slow
@pytest.mark.timing
def test_sigkill_loses_at_most_one_second_per_sensor_and_repair_makes_it_valid(tmp_path):
    proc = _start_capture(tmp_path, 60)
    path, seen_ns = _wait_for_chunk(tmp_path, proc, 1)
    time.sleep(KILL_AFTER_S)
    killed_ns = time.monotonic_ns()
    proc.kill()
    proc.wait()
    assert Session(path).status == "recording"
    assert verify(path)  # not yet valid: status, and maybe claimed frames without chunks

    result = runner.invoke(app, ["session", "repair", str(path)])
    assert result.exit_code == 0, result.output
    assert verify(path) == []
    session = Session(path)
    assert session.status == "repaired"
    for sensor in session.sensors:
        stamps, chunk = session.stamps_ns(sensor), chunk_length(session.fps(sensor))
        assert len(stamps) >= 2 * chunk  # the chunks on disk before the kill survive it and the repair
        # How far this host let the capture fall behind its sensors: chunk 1's last frame to chunk 1 seen on disk.
        behind_s = (seen_ns - stamps[2 * chunk - 1]) / 1e9
        lost_s = (killed_ns - stamps[-1]) / 1e9
        # one chunk (1 s) buffered + one frame period + the capture's lag + scheduling slack
        assert lost_s <= 1.0 + 1 / session.fps(sensor) + 2 * behind_s + 0.25, (sensor, lost_s, behind_s)
        assert session.stats(sensor).frames == session.n_frames(sensor) > 0
    assert {e.kind for e in session.events} >= {"repaired"}
    assert runner.invoke(app, ["session", "verify", str(path)]).exit_code == 0


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.slow
def test_sigint_and_sigterm_finish_the_session_cleanly(tmp_path, sig):
    proc = _start_capture(tmp_path, 60)
    path, _ = _wait_for_chunk(tmp_path, proc)
    time.sleep(0.3)  # into the next chunk: the clean finish also writes a part-filled one
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=15)
    assert proc.returncode == 0, err
    assert out.strip().splitlines()[-1] == str(path)
    session = Session(path)
    assert session.status == "complete"
    assert (session.events[-1].kind, session.events[-1].detail) == ("stop", sig.name)
    assert verify(path) == []


def test_repair_after_a_kill_between_resize_and_chunk_write(tmp_path, monkeypatch):
    monkeypatch.setattr("saeda_collect.session.writer.GROW_CHUNKS", 8)  # the counts below are for 8 chunks ahead
    path = killed_session(tmp_path)
    root = zarr.open_group(path, mode="r+")
    # The writer grew the arrays ahead (8 chunks); lidar: the 4th chunk reached frames, not stamps/counter
    assert root["lidar/frames"].shape[0] == 8 * 17 and root["radar/stamps_ns"].shape[0] == 8 * 8
    root["lidar/frames"][51:68] = np.ones((17, 6, 16), "uint16")
    # radar: frames grown further, mid-resize; plus a temporary file a kill left behind
    root["radar/frames"].resize((72, 5, 7))
    (path / "radar" / "frames" / "c" / "3.tmp.partial").write_bytes(b"half")
    assert any("missing on disk" in p for p in verify(path))

    report = repair(path)
    # lidar: 136 frames claimed, 68 in frames only, 51 in all three; radar: 72 claimed, 24 everywhere
    assert {(f.sensor, f.kept, f.trimmed, f.unwritten) for f in report.sensors} == {("lidar", 51, 17, 68), ("radar", 24, 0, 48)}
    assert verify(path) == []
    session = Session(path)
    assert [session.n_frames(s) for s in ("lidar", "radar")] == [51, 24]
    np.testing.assert_array_equal(session.counter("lidar"), np.arange(51))
    trimmed = {e.sensor: e.extra["trimmed"] for e in session.events if e.kind == "repaired"}
    assert trimmed == {"lidar": 17, "radar": 0}
    detail = next(e.detail for e in session.events if e.kind == "repaired" and e.sensor == "lidar")
    assert "trimmed 17 whose chunks" in detail and "68 that the arrays' shape counted but no chunk held" in detail
    assert not list(path.rglob("*.partial"))


def test_repair_leaves_a_finished_session_alone(tmp_path):
    path = killed_session(tmp_path)
    repair(path)
    before = (path / "zarr.json").read_text()
    result = runner.invoke(app, ["session", "repair", str(path)])
    assert result.exit_code == 0 and "nothing to repair" in result.output
    assert (path / "zarr.json").read_text() == before


def test_verify_reports_stamps_that_go_back_and_stats_that_disagree(tmp_path):
    path = killed_session(tmp_path)
    repair(path)
    root = zarr.open_group(path, mode="r+")
    stamps = root["radar/stamps_ns"]
    stamps[5] = stamps[4]
    attrs = dict(root.attrs)
    attrs["stats"]["lidar"]["frames"] = 7
    root.attrs.put(attrs)
    problems = verify(path)
    assert any("radar/stamps_ns: not strictly increasing at frame 5" in p for p in problems)
    assert any("stats.lidar.frames is 7 but the arrays hold 51" in p for p in problems)
    result = runner.invoke(app, ["session", "verify", str(path)])
    assert result.exit_code == 2 and "not strictly increasing" in result.output
