"""`saeda annotate` against a REAL headless Rerun viewer, its keys typed into a pseudo-terminal.

The viewer's time selection is set through `set_blueprint` with the component a drag in
the time panel writes; the screenshot shows the lane's new label in its class colour.
Needs Mesa's Vulkan driver (`apt-get install -y mesa-vulkan-drivers`); fails, never skips,
without it.
"""

from __future__ import annotations

import copy
import io
import json
import os
import pty
import re
import select
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from headless_viewer import spawn_headless, wait_for_timeline
from PIL import Image
from typer.testing import CliRunner

from saeda_collect.capture.run import simulated_capture_rig
from saeda_collect.capture.simulated import record_simulated
from saeda_collect.cli.main import app
from saeda_collect.review.segments import NO_CLASS, PALETTE
from saeda_collect.simulation.route import Leg

pytestmark = [pytest.mark.slow, pytest.mark.viewer]

SAEDA = Path(sys.executable).with_name("saeda")
ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]")
TILES_RGB = np.array([(PALETTE[1] >> s) & 0xFF for s in (16, 8, 0)], dtype=float)  # tiles: the floor task's second class
LANE_SHADE = 200 / 255  # a state lane draws its colour this bright (measured on the headless viewer)


class Pad:
    """`saeda annotate` in a pseudo-terminal: type keys, read the lines it prints."""

    def __init__(self, args: list[str], env: dict[str, str]) -> None:
        self.master, slave = pty.openpty()
        self.proc = subprocess.Popen([str(SAEDA), "annotate", *args], stdin=slave, stdout=slave, stderr=slave, env=env, close_fds=True)
        os.close(slave)
        self.text = ""

    def read_until(self, wanted: str, timeout_s: float = 60.0, start: int = 0) -> str:
        """What the pad printed from `start` on, once it holds `wanted`."""
        deadline = time.monotonic() + timeout_s
        while wanted not in self.text[start:]:
            left = deadline - time.monotonic()
            if left <= 0 or self.proc.poll() is not None and not select.select([self.master], [], [], 0)[0]:
                pytest.fail(f"the pad never printed {wanted!r}; it printed:\n{self.text}")
            if select.select([self.master], [], [], min(left, 0.5))[0]:
                try:
                    self.text += ANSI.sub("", os.read(self.master, 65536).decode(errors="replace")).replace("\r", "")
                except OSError:  # the pad exited and closed its end
                    pass
        return self.text[start:]

    def press(self, key: str, wanted: str) -> str:
        """Type `key`; what the pad printed in answer, up to `wanted`."""
        start = len(self.text)
        os.write(self.master, key.encode())
        return self.read_until(wanted, start=start)

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(10)
        os.close(self.master)


def select_range(viewer, start_s: float, end_s: float, timeline: str = "session_time") -> None:
    """What a drag in the time panel writes: the blueprint's time selection (and its timeline)."""
    blueprint = copy.deepcopy(viewer.get_blueprint(of="recording").blueprint)
    panel = blueprint.setdefault("/time_panel", {}).setdefault("TimePanelBlueprint", {})
    panel.update(timeline=timeline, time_selection={"min": round(start_s * 1e9), "max": round(end_s * 1e9)})
    viewer.set_blueprint(blueprint, of="recording")


def screenshot(viewer) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(viewer.take_screenshot())).convert("RGB")).astype(float)


def lane_rows(shot: np.ndarray) -> np.ndarray:
    """Rows of the screenshot crossed by lane segments of unlabelled windows (a long run of their grey)."""
    grey = np.array([(NO_CLASS["unlabelled"] >> s) & 0xFF for s in (16, 8, 0)]) * LANE_SHADE
    return np.flatnonzero((np.abs(shot - grey).max(axis=-1) <= 8).sum(axis=1) >= 300)


def class_pixels(shot: np.ndarray, rows: np.ndarray, rgb: np.ndarray) -> int:
    """Pixels in `rows` of a class's hue (the lanes draw their colours at ~78% brightness)."""
    band = shot[rows]
    bright = band.max(axis=-1, keepdims=True)
    same_hue = np.abs(band / np.maximum(bright, 1) - rgb / rgb.max()).max(axis=-1) <= 0.06
    return int((same_hue & (bright[..., 0] >= 100)).sum())


@pytest.fixture
def session(tmp_path: Path) -> Path:
    legs = (Leg("tiles", 20.0), Leg("thin_carpet", 16.0))
    rig = simulated_capture_rig("floor", None, seed=6, route=legs)
    return record_simulated(rig, tmp_path, task="floor", label=None, duration_s=36.0).path


@pytest.fixture(autouse=True)
def vulkan(monkeypatch) -> None:
    monkeypatch.setenv("WGPU_BACKEND", "vulkan")  # Mesa's GL path fails: "Failed to get render context"


def test_drag_a_range_press_a_key_and_the_viewer_shows_the_new_label(session: Path):
    env = dict(os.environ)
    viewer = spawn_headless()
    pad = Pad([str(session), "--viewer", viewer.url, "--annotator", "ana"], env)
    try:
        pad.read_until("windows left to label")
        wait_for_timeline(viewer, 30_000_000_000)
        time.sleep(1.0)  # the viewer draws what it ingested on its next frame
        before = screenshot(viewer)
        lanes = lane_rows(before)
        assert lanes.size and class_pixels(before, lanes, TILES_RGB) == 0  # every window unlabelled
        select_range(viewer, 0.002, 20.0)  # from the first frames (a selection cannot start before them)
        line = pad.press("2", " left\n")
        assert "tiles on selection 0.00-20.00 s: 5 window(s) w0-w4 unlabelled -> tiles" in line, line
        time.sleep(1.0)
        assert class_pixels(screenshot(viewer), lanes, TILES_RGB) > 5 * 2000  # five windows' segments now in the tiles colour
        select_range(viewer, 0.0, 20.0, timeline="lidar_frame")
        assert "3: the time selection is on timeline 'lidar_frame', not 'session_time'" in pad.press("3", "select again\n")
        assert "undo: 5 window(s) w0-w4 tiles -> unlabelled" in pad.press("u", " left\n")
        pad.press("q", "bye")
        assert pad.proc.wait(20) == 0
    finally:
        pad.close()
        viewer.quit()
    shown = json.loads(CliRunner().invoke(app, ["label", "show", str(session), "--json"]).output)["sessions"][0]
    assert [(c["window"], c["old"], c["new"], c["annotator"]) for c in shown["history"][:2]] == [
        (0, None, "tiles", "ana"),
        (1, None, "tiles", "ana"),
    ]
    assert len(shown["history"]) == 10 and all(w["label"] is None for w in shown["windows"])


def test_the_viewer_gone_is_one_line_and_nothing_written(session: Path):
    env = dict(os.environ)
    viewer = spawn_headless()
    pad = Pad([str(session), "--viewer", viewer.url], env)
    try:
        pad.read_until("windows left to label")
        viewer.quit()
        line = pad.press("2", "start it again and rerun `saeda annotate`\n")
        assert "Traceback" not in line and line.startswith("2: the Rerun viewer at"), line
        pad.press("q", "bye")
        assert pad.proc.wait(20) == 0
    finally:
        pad.close()
    assert json.loads(CliRunner().invoke(app, ["label", "show", str(session), "--json"]).output)["sessions"][0]["history"] == []


def test_the_pad_needs_a_terminal(session: Path):
    viewer = spawn_headless()
    try:
        done = subprocess.run(
            [str(SAEDA), "annotate", str(session), "--viewer", viewer.url],
            stdin=subprocess.DEVNULL,
            capture_output=True,
            text=True,
            timeout=60,
        )
    finally:
        viewer.quit()
    assert done.returncode == 2 and done.stderr.count("\n") == 1
    assert "the label pad reads single keys from a terminal, and stdin is not one" in done.stderr
