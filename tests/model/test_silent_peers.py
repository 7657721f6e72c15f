"""Peers that never answer (issue 20 part 5): a dask scheduler that takes the connection and
never speaks, and torchrun jobs whose ranks cannot meet or lose one. Each is one line and a
non-zero exit within a bounded wait, never a hang or a torch traceback.

Real processes and sockets on 127.0.0.1: the CLI in a subprocess, ranks launched by hand
with the variables torchrun would set (RANK, WORLD_SIZE, MASTER_ADDR, MASTER_PORT)."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from model_datasets import build_dataset
from s3_server import free_port

from saeda_model.cluster import CONNECT_S

pytestmark = pytest.mark.slow  # real processes, and waits of up to JOIN_TIMEOUT_S

JOIN_TIMEOUT_S = 8  # SAEDA_JOIN_TIMEOUT_S for these ranks (30 s by default): the wait is what is tested, not its length

SAEDA = str(Path(sys.executable).with_name("saeda"))
STARTUP_S = 60  # a process importing torch and opening the dataset on a loaded 2-core machine
TRAIN = ["--method", "target-only", "--labelled-per-class", "0", "--size", "4x4"]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> str:
    return f"{build_dataset(tmp_path_factory.mktemp('peers'), sessions_per_class=3, seconds=12.0)}@1.0.0"


def one_line(result: subprocess.CompletedProcess, *needles: str) -> str:
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr[-3000:]
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and all(n in lines[0] for n in needles), lines
    return lines[0]


def rank_env(rank: int, world_size: int, port: int) -> dict[str, str]:
    return os.environ | {
        "RANK": str(rank),
        "WORLD_SIZE": str(world_size),
        "LOCAL_RANK": str(rank),
        "MASTER_ADDR": "127.0.0.1",
        "MASTER_PORT": str(port),
        "OMP_NUM_THREADS": "1",
        "SAEDA_JOIN_TIMEOUT_S": str(JOIN_TIMEOUT_S),
    }


def start(args: list, env: dict[str, str]) -> subprocess.Popen:
    return subprocess.Popen([SAEDA, *map(str, args)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def finished(proc: subprocess.Popen, timeout: float) -> subprocess.CompletedProcess:
    """Its result, or killed (a hang) and the test failed."""
    try:
        stdout, stderr = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        pytest.fail(f"{proc.args} still running after {timeout:.0f} s")
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)


@pytest.mark.timing
def test_a_scheduler_that_takes_the_connection_and_never_speaks_is_one_line(dataset, tmp_path):
    """`sweep --scheduler` to such a listener ran 121 s (dask's Client waited 300+ s)."""
    with socket.create_server(("127.0.0.1", 0)) as listener:  # the kernel takes connections; no one answers
        address = f"tcp://127.0.0.1:{listener.getsockname()[1]}"
        began = time.monotonic()
        result = subprocess.run(
            [
                SAEDA,
                "sweep",
                dataset,
                "--methods",
                "target-only",
                "--budgets",
                "1",
                "--seeds",
                "1",
                "--no-columns",
                "--size",
                "4x4",
                "--scheduler",
                address,
                "--out",
                str(tmp_path / "s"),
            ],
            capture_output=True,
            text=True,
            timeout=CONNECT_S + STARTUP_S,
        )
    one_line(result, address, "did not answer as a dask scheduler")
    assert time.monotonic() - began < CONNECT_S + STARTUP_S


def test_world_size_without_the_other_launch_variables_is_one_line(dataset, tmp_path):
    """WORLD_SIZE=2 alone gave a 60-line traceback."""
    env = {k: v for k, v in os.environ.items() if k not in ("RANK", "MASTER_ADDR", "MASTER_PORT")} | {"WORLD_SIZE": "2"}
    result = subprocess.run(
        [SAEDA, "train", dataset, *TRAIN, "--out", str(tmp_path / "run")], capture_output=True, text=True, env=env, timeout=STARTUP_S
    )
    one_line(result, "WORLD_SIZE=2", "RANK", "MASTER_ADDR", "torchrun")


@pytest.mark.timing
def test_a_rank_without_its_peer_waits_a_bounded_time_then_says_so(dataset, tmp_path):
    """WORLD_SIZE=2 RANK=0 with no peer hung silently (>= 120 s)."""
    began = time.monotonic()
    result = finished(start(["train", dataset, *TRAIN, "--out", tmp_path / "run"], rank_env(0, 2, free_port())), JOIN_TIMEOUT_S + STARTUP_S)
    one_line(result, "rank 0", "not every rank came", "WORLD_SIZE")
    assert time.monotonic() - began < JOIN_TIMEOUT_S + STARTUP_S
    assert not (tmp_path / "run").exists()


@pytest.mark.timing
def test_ranks_of_different_world_sizes_each_say_so(dataset, tmp_path):
    """Rank 0 of 2 and rank 1 of 3 hung silently."""
    port = free_port()
    procs = [start(["train", dataset, *TRAIN, "--out", tmp_path / "run"], rank_env(rank, size, port)) for rank, size in ((0, 2), (1, 3))]
    first, second = [finished(p, JOIN_TIMEOUT_S + STARTUP_S) for p in procs]
    one_line(first, "rank 0 has WORLD_SIZE=2 but rank 1 has 3")
    one_line(second, "rank 1 of WORLD_SIZE=3", "not every rank came")


def test_the_rank_that_survives_a_killed_peer_says_so_in_one_line(dataset, tmp_path):
    """It printed a torch traceback (gloo's "Connection reset by peer")."""
    port = free_port()
    long_fit = ["--epochs", "2000", "--param", "patience=2000"]  # still training when its peer dies
    survivor, doomed = (start(["train", dataset, *TRAIN, *long_fit, "--out", tmp_path / "run"], rank_env(rank, 2, port)) for rank in (0, 1))
    time.sleep(10)  # both past the meeting, on a quiet host (a kill before it is the bounded wait above, also one line)
    doomed.kill()
    result = finished(survivor, JOIN_TIMEOUT_S + STARTUP_S)
    line = one_line(result, "rank 0")
    assert "another rank stopped" in line or "not every rank came" in line, line
    assert not (tmp_path / "run").exists()
