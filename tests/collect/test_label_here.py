"""`saeda label here`: the viewer's time cursor -> session + seconds -> window -> a label with history.

Unit tests drive the cursor logic with ViewerState objects shaped as the viewer
reports them; the last test drives a REAL headless Rerun viewer (Mesa's
lavapipe Vulkan driver on the CPU: `apt-get install -y mesa-vulkan-drivers`).
"""

from __future__ import annotations

import json
import re
import time
from pathlib import Path

import pytest
import rerun as rr
from headless_viewer import free_port, rerun_executable, spawn_headless, wait_for_timeline
from rerun.experimental import Recording, Timeline, ViewerClient, ViewerState
from review_sessions import make_session
from typer.testing import CliRunner

from saeda_collect.cli.main import app
from saeda_collect.errors import LabelError
from saeda_collect.review import ViewerError, log_review, open_review
from saeda_collect.review.cursor import Cursor, cursor_session, read_cursor, recording_session, window_under
from saeda_collect.windows import Window

runner = CliRunner()
URL = "rerun+http://127.0.0.1:9876/proxy"


def _recording(
    session_id: str = "s1", timeline: str | None = "session_time", t_ns: int | None = 8_500_000_000, app_id: str = "saeda_review"
) -> Recording:
    """One recording as `ViewerClient.get_state()` reports it (store id and location as a real viewer writes them)."""
    timelines = [Timeline("session_time", "duration", 0, 12_000_000_000), Timeline("lidar_frame", "sequence", 0, 203)]
    return Recording(
        f"Recording:{app_id}:{session_id}", f"about:recording?app_id={app_id}&recording_id={session_id}", timelines, timeline, t_ns
    )


def _state(*recordings: Recording, active: int | None = 0) -> ViewerState:
    store = None if active is None else recordings[active].store_id
    return ViewerState("about:recording", store, list(recordings), [], [], None, "0.41.0")


def _windows(*bounds: tuple[float, float]) -> list[Window]:
    return [Window(i, start, end, {}, False, ()) for i, (start, end) in enumerate(bounds)]


def test_cursor_reads_session_and_seconds_of_the_active_recording():
    state = _state(_recording("other", t_ns=1_000_000_000), _recording("s1"), active=1)
    assert read_cursor(state, URL) == Cursor("s1", 8.5, "Recording:saeda_review:s1")
    assert read_cursor(_state(_recording("only"), active=None), URL).session_id == "only"


@pytest.mark.parametrize(
    ("state", "message"),
    [
        (_state(_recording(timeline="lidar_frame", t_ns=40)), "time cursor is on timeline 'lidar_frame', not 'session_time'"),
        (_state(_recording(timeline=None, t_ns=None)), f"the Rerun viewer at {URL} has no time cursor"),
        (ViewerState("rerun://catalog", None, [], [], [], None, "0.41.0"), f"the Rerun viewer at {URL} has no recording open"),
        (_state(_recording("a"), _recording("b"), active=None), "has 2 recordings open and none is active"),
    ],
)
def test_cursor_refuses_what_names_no_time(state, message):
    with pytest.raises(ViewerError, match=re.escape(message)):
        read_cursor(state, URL)


def test_recording_session_only_from_review_recordings():
    assert recording_session(_recording("abc-1")) == "abc-1"
    assert recording_session(_recording("abc-1", app_id="rerun_example")) is None
    no_location = Recording("Recording:saeda_review:x:y", "", [], None, None)
    assert recording_session(no_location) == "x:y"  # the store id's last field is the recording id, colons and all


def test_window_under_picks_the_nearest_middle_of_overlapping_windows():
    windows = _windows((0.0, 5.0), (3.0, 8.0), (6.0, 11.0))
    assert window_under(Cursor("s", 8.5, "r"), windows, "s").id == 2
    assert window_under(Cursor("s", 4.8, "r"), windows, "s").id == 1  # in 0 and 1; 1's middle (5.5) is nearer
    assert window_under(Cursor("s", 0.0, "r"), windows, "s").id == 0
    with pytest.raises(LabelError, match=r"under the cursor at 11\.500 s; its windows cover 0\.000 \.\. 11\.000 s"):
        window_under(Cursor("s", 11.5, "r"), windows, "s")


def test_cursor_session_prefers_the_recording_and_checks_it():
    assert cursor_session(Cursor("b", 1.0, "r"), None, ["a", "b"], "T") == "b"
    assert cursor_session(Cursor(None, 1.0, "r"), None, ["a"], "T") == "a"
    assert cursor_session(Cursor(None, 1.0, "r"), "b", ["a", "b"], "T") == "b"
    for cursor, given, message in [
        (Cursor("b", 1.0, "r"), "a", "--session a but the viewer shows session b"),
        (Cursor("c", 1.0, "r"), None, "the viewer shows session c, which T does not hold"),
        (Cursor(None, 1.0, "r"), None, "names no session and T holds 2; give --session ID"),
        (Cursor(None, 1.0, "r"), "z", "--session z: T holds no such session"),
    ]:
        with pytest.raises(LabelError, match=message):
            cursor_session(cursor, given, ["a", "b"], "T")


class _FakeClient:
    def __init__(self, state: ViewerState) -> None:
        self.state = state

    def get_state(self) -> ViewerState:
        return self.state


def _fake_viewer(monkeypatch, state: ViewerState) -> list[str]:
    urls: list[str] = []

    def connect(cls, url):
        urls.append(url)
        return _FakeClient(state)

    monkeypatch.setattr(ViewerClient, "connect", classmethod(connect))
    return urls


def _run(*args):
    return runner.invoke(app, [str(a) for a in args])


def _shown(session: Path, session_id: str) -> dict:
    doc = json.loads(_run("label", "show", session, "--json").output)
    return next(s for s in doc["sessions"] if s["session_id"] == session_id)


def _session_id(session: Path) -> str:
    return open_review(str(session)).session.session_id


def test_label_here_labels_the_window_under_the_cursor_with_history(tmp_path, monkeypatch):
    session = make_session(tmp_path)
    sid = _session_id(session)
    urls = _fake_viewer(monkeypatch, _state(_recording(sid, t_ns=8_500_000_000)))
    result = _run("label", "here", session, "--label", "wet_tiles", "--annotator", "ana", "--note", "puddle")
    assert result.exit_code == 0, result.output
    assert result.output == f"{sid} window 2 (6.000 .. 11.000 s, cursor at 8.500 s): tiles -> wet_tiles\n"
    assert urls == [URL]  # the port `saeda review --spawn` listens on
    shown = _shown(session, sid)
    assert [w["label"] for w in shown["windows"]] == ["tiles", "tiles", "wet_tiles"]
    (change,) = shown["history"]
    assert (change["window"], change["old"], change["new"], change["annotator"], change["note"]) == (
        2,
        "tiles",
        "wet_tiles",
        "ana",
        "puddle",
    )
    assert change["source"] == "viewer cursor at 8.500 s"
    again = _run("label", "here", session, "--label", "wet_tiles", "--viewer", "rerun+http://127.0.0.1:1234/proxy")
    assert again.exit_code == 0 and again.output.endswith("already wet_tiles, nothing changed\n")
    assert urls[-1] == "rerun+http://127.0.0.1:1234/proxy" and len(_shown(session, sid)["history"]) == 1


@pytest.mark.parametrize(
    ("recording", "args", "message"),
    [
        (
            _recording("s1", timeline="radar_frame", t_ns=3),
            (),
            "error: the viewer's time cursor is on timeline 'radar_frame', not 'session_time'",
        ),
        (_recording("not-this-one"), (), "error: the viewer shows session not-this-one, which"),
        (_recording("x", app_id="other_app", t_ns=11_500_000_000), (), "error: no window of session"),
        (_recording("x", app_id="other_app"), ("--label", "lava"), "error: viewer cursor at 8.500 s: label 'lava' is not in task 'floor'"),
    ],
)
@pytest.mark.slow
def test_label_here_refuses_in_one_line(tmp_path, monkeypatch, recording, args, message):
    session = make_session(tmp_path)
    _fake_viewer(monkeypatch, _state(recording))
    result = _run("label", "here", session, "--label", "leather", *args)
    assert result.exit_code == 2
    assert result.output.startswith(message) and result.output.count("\n") == 1, result.output
    assert _shown(session, _session_id(session))["history"] == []


def test_label_here_with_no_viewer_says_to_spawn_one(tmp_path):
    url = f"rerun+http://127.0.0.1:{free_port()}/proxy"  # nothing listens there
    result = _run("label", "here", make_session(tmp_path, seconds=6), "--label", "leather", "--viewer", url)
    assert result.exit_code == 2 and result.output.count("\n") == 1
    assert result.output.startswith(f"error: no Rerun viewer answers at {url} (")
    assert "`saeda review TARGET --spawn` first" in result.output
    bad = _run("label", "here", make_session(tmp_path / "b", seconds=6), "--label", "leather", "--viewer", "http://x:1/")
    assert bad.exit_code == 2 and bad.output.startswith("error: --viewer http://x:1/: not a viewer URL")


@pytest.mark.slow
@pytest.mark.viewer
def test_label_here_against_a_real_headless_viewer(tmp_path, monkeypatch):
    """Needs Mesa's Vulkan driver (`apt-get install -y mesa-vulkan-drivers`); fails, never skips, without it."""
    monkeypatch.setenv("WGPU_BACKEND", "vulkan")  # Mesa's GL path fails: "Failed to get render context"
    session = make_session(tmp_path)
    item = open_review(str(session))
    viewer = spawn_headless()
    try:
        rec = rr.RecordingStream("saeda_review", recording_id=item.session.session_id)
        rec.connect_grpc(url=viewer.url)
        log_review(rec, item)
        rec.flush()
        wait_for_timeline(viewer, 11_000_000_000)
        viewer.set_time("lidar_frame", sequence=10, play_state="paused")
        wrong = _run("label", "here", session, "--label", "leather", "--viewer", viewer.url)
        assert wrong.exit_code == 2 and "on timeline 'lidar_frame', not 'session_time'" in wrong.output
        viewer.set_time("session_time", duration=8.5, play_state="paused")  # the middle of window 2 (6 .. 11 s)
        result = _run("label", "here", session, "--label", "leather", "--annotator", "bo", "--viewer", viewer.url)
        rec.disconnect()
    finally:
        viewer.quit()
    assert result.exit_code == 0, result.output
    assert result.output == f"{item.session.session_id} window 2 (6.000 .. 11.000 s, cursor at 8.500 s): tiles -> leather\n"
    shown = _shown(session, item.session.session_id)
    assert [w["label"] for w in shown["windows"]] == ["tiles", "tiles", "leather"]
    assert [(c["window"], c["old"], c["new"], c["annotator"]) for c in shown["history"]] == [(2, "tiles", "leather", "bo")]


@pytest.mark.slow
@pytest.mark.viewer
def test_label_here_against_the_readmes_headless_viewer_of_a_review_file(tmp_path):
    """The README's way without a screen, its command line as written there (on a free
    port instead of 9876), then `label here` against it."""
    import os
    import shlex
    import signal
    import subprocess

    readme = (Path(__file__).parents[2] / "README.md").read_text()
    (documented,) = {line.split("  #")[0] for line in readme.splitlines() if line.startswith("WGPU_BACKEND=vulkan rerun")}
    assert documented == "WGPU_BACKEND=vulkan rerun --headless --port 9876 FILE.rrd"
    session = make_session(tmp_path)
    rrd = tmp_path / "review.rrd"
    assert _run("review", session, "--out", rrd).exit_code == 0
    port = free_port()
    setting, program, *args = shlex.split(documented.replace("9876", str(port)).replace("FILE.rrd", str(rrd)))
    env = os.environ | dict([setting.split("=")])
    # its own process group: `rerun` is a Python entry point whose child is the viewer, and
    # terminating the entry point alone left the viewer running after the test
    viewer_process = subprocess.Popen(
        [rerun_executable() if program == "rerun" else program, *args],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    url = f"rerun+http://127.0.0.1:{port}/proxy"
    try:
        viewer = _connect(url, viewer_process)
        wait_for_timeline(viewer, 11_000_000_000)
        viewer.set_time("session_time", duration=8.5, play_state="paused")
        result = _run("label", "here", session, "--label", "leather", "--viewer", url)
    finally:
        os.killpg(viewer_process.pid, signal.SIGTERM)
        viewer_process.wait(timeout=30)
    assert result.exit_code == 0, result.output
    assert result.output.endswith("window 2 (6.000 .. 11.000 s, cursor at 8.500 s): tiles -> leather\n")


def _connect(url: str, process, timeout_s: float = 30.0) -> ViewerClient:
    """The viewer `process` serves at `url`, once it answers; the timeout bounds a viewer that never starts."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if process.poll() is not None:
            pytest.fail(f"the headless viewer exited ({process.returncode}): {process.stderr.read().decode()[-2000:]}")
        try:
            viewer = ViewerClient.connect(url)
            viewer.get_state()
            return viewer
        except (OSError, RuntimeError):
            time.sleep(0.2)
    pytest.fail(f"no headless viewer answered at {url} within {timeout_s:g} s")
