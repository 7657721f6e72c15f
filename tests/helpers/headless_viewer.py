"""A real headless Rerun viewer for the tests that drive one (Mesa's lavapipe Vulkan driver
on the CPU: `apt-get install -y mesa-vulkan-drivers`, WGPU_BACKEND=vulkan)."""

from __future__ import annotations

import shutil
import socket
import sys
import time
from pathlib import Path

import pytest
from rerun.experimental import ViewerClient


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def rerun_executable() -> str:
    # The viewer ships in this interpreter's bin/, which need not be on PATH.
    found = shutil.which("rerun") or shutil.which("rerun", path=str(Path(sys.executable).parent))
    assert found, "the `rerun` viewer executable (from rerun-sdk) is missing"
    return found


def spawn_headless() -> ViewerClient:
    """A headless viewer on a free port; the test fails (never skips) where none can start."""
    viewer = ViewerClient.spawn(headless=True, port=free_port(), hide_welcome_screen=True, executable_path=rerun_executable())
    try:
        viewer.get_state()
    except (OSError, RuntimeError) as err:
        viewer.quit()
        pytest.fail(
            f"the headless Rerun viewer did not start ({err}); it needs `apt-get install -y mesa-vulkan-drivers` and WGPU_BACKEND=vulkan"
        )
    return viewer


def wait_for_timeline(viewer: ViewerClient, end_ns: int, timeout_s: float = 10.0) -> None:
    """Until the viewer holds session_time up to `end_ns`: set_time on a timeline not yet ingested would miss."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for recording in viewer.get_state().recordings:
            if any(t.name == "session_time" and (t.end or 0) >= end_ns for t in recording.timelines):
                return
        time.sleep(0.1)
    pytest.fail(f"the viewer never showed session_time up to {end_ns} ns: {viewer.get_state()}")
