"""The label pad as a page (`saeda annotate --web`): a real headless Chromium presses keys on
the page, the labels land through set_labels with history, bad states and hostile text are
shown as text; the server refuses what is not the page's request; the terminal and the
web face give the same lines for the same keys."""

from __future__ import annotations

import contextlib
import http.client
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import termios
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from io import StringIO
from pathlib import Path

import pytest
from cli_checks import refused
from headless_chromium import headless_chromium
from rich.console import Console
from selenium.webdriver.common.by import By
from selenium.webdriver.support.ui import WebDriverWait
from typer.testing import CliRunner

from saeda_collect.annotate.annotation import RECENT, Annotation
from saeda_collect.annotate.pad import run_pad
from saeda_collect.annotate.scripted import ScriptedViewer
from saeda_collect.annotate.viewer_link import TimeRange
from saeda_collect.annotate.web import MAX_BODY, PadServer, serve_pad
from saeda_collect.capture.run import simulated_capture_rig
from saeda_collect.capture.simulated import record_simulated
from saeda_collect.cli.main import app
from saeda_collect.errors import DiskError
from saeda_collect.labels import SessionLabels
from saeda_collect.simulation.route import Leg

pytestmark = pytest.mark.slow

LEGS = (Leg("tiles", 14.0), Leg("thin_carpet", 14.0))  # one change, at 14 s
HOSTILE = '<script>document.title="pwned"</script><img src=x onerror="document.title=\'pwned\'">'
WAIT_S = 20  # how long the browser may take to show an answer before the test fails (no timing claim)
KEYS = ["2", "n", "3", "x", "u", "p", "u", "u", "q"]  # labels, moves, a bad key, undoes, quits


@pytest.fixture(scope="module")
def route_session(tmp_path_factory) -> Path:
    rig = simulated_capture_rig("floor", None, seed=5, route=LEGS)
    return record_simulated(rig, tmp_path_factory.mktemp("route"), task="floor", label=None, duration_s=28.0).path


@pytest.fixture
def session(route_session, tmp_path) -> Path:
    """A copy of the route session, so each test labels its own."""
    return Path(shutil.copytree(route_session, tmp_path / route_session.name))


def pad_of(session: Path, viewer: ScriptedViewer, annotator: str = "ana") -> Annotation:
    return Annotation(lambda: SessionLabels(session), SessionLabels(session).session.session_id, viewer, annotator)


def shown(session: Path) -> dict:
    """`saeda label show --json` of the session."""
    result = CliRunner().invoke(app, ["label", "show", str(session), "--json"])
    assert result.exit_code == 0, result.output
    return json.loads(result.output)["sessions"][0]


@contextlib.contextmanager
def serving(annotation: Annotation) -> Iterator[PadServer]:
    """The pad's server on a free port, served from a thread, stopped after the test."""
    with PadServer(annotation, 0) as server:
        thread = threading.Thread(target=server.serve_forever, daemon=True)
        thread.start()
        try:
            yield server
        finally:
            server.shutdown()
            thread.join()


def request(port: int, method: str, path: str, body: bytes | None = None, headers: dict | None = None) -> tuple[int, dict, bytes]:
    """One plain HTTP request (JSON by default; a Host header given replaces http.client's): status, headers, body."""
    connection = http.client.HTTPConnection("127.0.0.1", port, timeout=WAIT_S)
    try:
        connection.request(method, path, body=body, headers={"Content-Type": "application/json", **(headers or {})})
        reply = connection.getresponse()
        return reply.status, dict(reply.getheaders()), reply.read()
    finally:
        connection.close()


def ask(server: PadServer, method: str, path: str, body: bytes | None = None, headers: dict | None = None) -> tuple[int, dict, dict]:
    """A request whose answer is JSON."""
    status, reply_headers, data = request(server.port, method, path, body, headers)
    return status, reply_headers, json.loads(data) if data else {}


def press(server: PadServer, key: str) -> dict:
    status, _, reply = ask(server, "POST", "/key", json.dumps({"key": key}).encode())
    assert status == 200, reply
    return reply["outcome"]


# --- in a real browser -----------------------------------------------------------------


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    with headless_chromium() as driver:
        yield driver


def text_of(driver, element_id: str) -> str:
    return driver.find_element(By.ID, element_id).text


def wait_for(driver, element_id: str, check) -> str:
    """The text of `element_id` once `check(text)` holds."""
    WebDriverWait(driver, WAIT_S).until(lambda d: check(text_of(d, element_id)))
    return text_of(driver, element_id)


def click(driver, key: str) -> None:
    driver.find_element(By.CSS_SELECTOR, f'#keys button[data-key="{key}"]').click()


def type_key(driver, key: str) -> None:
    driver.find_element(By.TAG_NAME, "body").send_keys(key)


def test_the_page_labels_the_selection_undoes_and_shows_a_bad_state(browser, session):
    viewer = ScriptedViewer()
    annotation = pad_of(session, viewer)
    with serving(annotation) as server:
        browser.get(server.url)
        wait_for(browser, "keys", lambda t: "q" in t)
        buttons = [b.text for b in browser.find_elements(By.CSS_SELECTOR, "#keys button")]
        assert buttons == [f"{key} {meaning}" for key, meaning in annotation.legend()]  # the legend, a button a key
        assert len(buttons) == 8 + 5 and buttons[1] == "2 tiles" and buttons[-1] == "q quit"  # floor's 8 classes, s n p u q
        total = len(annotation.windows)
        assert text_of(browser, "progress") == f"{total} of {total} windows left to label"

        viewer.span = TimeRange(0.0, 14.5)
        click(browser, "2")
        line = wait_for(browser, "status", lambda t: t.startswith("tiles on"))
        assert line.startswith("tiles on selection 0.00-14.50 s: 4 window(s) w0-w3 unlabelled -> tiles"), line
        assert line.endswith(f"; {total - 4} left") and text_of(browser, "progress") == f"{total - 4} of {total} windows left to label"
        after = shown(session)
        assert [w["label"] for w in after["windows"][:5]] == ["tiles"] * 4 + [None]
        assert [(c["window"], c["old"], c["new"], c["annotator"]) for c in after["history"]] == [
            (i, None, "tiles", "ana") for i in range(4)
        ]

        type_key(browser, "u")  # the keyboard presses the same keys as the buttons
        undone = wait_for(browser, "status", lambda t: t.startswith("undo"))
        assert undone.startswith("undo: 4 window(s) w0-w3 tiles -> unlabelled")
        after = shown(session)
        assert all(w["label"] is None for w in after["windows"]) and len(after["history"]) == 8

        viewer.span = TimeRange(10.0, 13.0)  # shorter than a window: holds none wholly
        click(browser, "3")
        bad = wait_for(browser, "status", lambda t: t.startswith("3:"))
        assert "no window lies wholly inside 10.0..13.0 s" in bad and bad.count("\n") == 0
        assert "bad" in browser.find_element(By.ID, "status").get_attribute("class")
        assert len(shown(session)["history"]) == 8  # nothing written
        assert text_of(browser, "recent").splitlines() == annotation.recent

        click(browser, "q")
        wait_for(browser, "status", lambda t: t == "bye")
        assert all(not b.is_enabled() for b in browser.find_elements(By.CSS_SELECTOR, "#keys button"))


def test_the_page_shows_hostile_text_as_text_and_runs_none_of_it(browser, session):
    viewer = ScriptedViewer()
    annotation = pad_of(session, viewer, annotator=HOSTILE)
    with serving(annotation) as server:
        browser.get(server.url)
        assert wait_for(browser, "annotator", lambda t: t != "") == HOSTILE
        viewer.span, viewer.timeline = TimeRange(0.0, 14.5), HOSTILE  # a timeline name from the viewer, in the status line
        click(browser, "2")
        line = wait_for(browser, "status", lambda t: t.startswith("2:"))
        assert f"on timeline {HOSTILE!r}" in line
        viewer.timeline = "session_time"
        click(browser, "2")  # a change by the hostile annotator, in history as given
        wait_for(browser, "status", lambda t: t.startswith("tiles on"))
        assert browser.find_elements(By.CSS_SELECTOR, "#annotator *, #status *, #recent li *") == []  # no element made of the text
        assert browser.title == "saeda label pad"  # neither the script nor the onerror ran
        assert {c["annotator"] for c in shown(session)["history"]} == {HOSTILE}


# --- the server's refusals, with plain HTTP ---------------------------------------------

KEY = json.dumps({"key": "2"}).encode()


@pytest.mark.parametrize(
    ("method", "path", "body", "headers", "status", "says"),
    [
        ("PUT", "/key", KEY, {}, 405, "PUT is not served here"),
        ("DELETE", "/state", None, {}, 405, "DELETE is not served here"),
        ("BREW", "/key", KEY, {}, 501, "Unsupported method"),
        ("POST", "/key", b"{" * (MAX_BODY + 1), {}, 413, f"at most {MAX_BODY}"),
        ("POST", "/key", b"{'key': 2", {}, 400, "not JSON"),
        ("POST", "/key", b"\xff\xfe", {}, 400, "not JSON"),
        ("POST", "/key", json.dumps({"key": "23"}).encode(), {}, 400, "one character"),
        ("POST", "/key", json.dumps({"key": 2}).encode(), {}, 400, "one character"),
        ("POST", "/key", json.dumps(["2"]).encode(), {}, 400, "one character"),
        ("POST", "/key", json.dumps({"key": "2", "more": 1}).encode(), {}, 400, "one character"),
        ("POST", "/key", KEY, {"Content-Type": "text/plain"}, 415, "application/json"),
        ("POST", "/key", KEY, {"Host": "evil.example:80"}, 403, "'evil.example:80' is not this pad"),
        ("GET", "/state", None, {"Host": "rebound.example"}, 403, "is not this pad"),
        ("POST", "/key", KEY, {"Origin": "http://evil.example"}, 403, "Origin 'http://evil.example'"),
        ("POST", "/labels", KEY, {}, 404, "no endpoint '/labels'"),
        ("GET", "/../etc/passwd", None, {}, 404, "no page"),
    ],
)
def test_the_server_refuses_what_is_not_the_pages_request(session, method, path, body, headers, status, says):
    annotation = pad_of(session, ScriptedViewer())
    with serving(annotation) as server:
        got, reply_headers, reply = ask(server, method, path, body, headers)
        assert (got, says in reply["error"]) == (status, True), reply
        assert reply["error"].count("\n") == 0 and "default-src 'none'" in reply_headers["Content-Security-Policy"]
        assert annotation.recent == [] and shown(session)["history"] == []  # no key was pressed


def test_a_body_without_a_length_is_refused(session):
    annotation = pad_of(session, ScriptedViewer())
    with serving(annotation) as server:
        connection = http.client.HTTPConnection("127.0.0.1", server.port, timeout=WAIT_S)
        connection.putrequest("POST", "/key")
        connection.putheader("Content-Type", "application/json")
        connection.putheader("Transfer-Encoding", "chunked")
        connection.endheaders()
        connection.send(b"c\r\n" + KEY + b"\r\n0\r\n\r\n")
        reply = connection.getresponse()
        assert reply.status == 411 and "Content-Length" in json.loads(reply.read())["error"]
        connection.close()
    assert annotation.recent == []


def test_the_page_and_its_answers_carry_the_security_headers(session):
    with serving(pad_of(session, ScriptedViewer())) as server:
        for path, media_type in (
            ("/", "text/html"),
            ("/pad.js", "text/javascript"),
            ("/pad.css", "text/css"),
            ("/state", "application/json"),
        ):
            status, headers, body = request(server.port, "GET", path)
            assert (status, headers["Content-Type"].split(";")[0]) == (200, media_type) and body
            assert headers["X-Content-Type-Options"] == "nosniff" and headers["X-Frame-Options"] == "DENY"
            csp = headers["Content-Security-Policy"]
            assert "script-src 'self'" in csp and "unsafe-inline" not in csp and "require-trusted-types-for 'script'" in csp
        state = ask(server, "GET", "/state", headers={"Host": f"localhost:{server.port}"})[2]
        assert state["progress"] == f"{state['total']} of {state['total']} windows left to label" and state["left"] == state["total"]


# --- one annotation, two faces ----------------------------------------------------------


def test_the_terminal_and_the_web_face_give_the_same_lines_for_the_same_keys(route_session, tmp_path):
    lines = {}
    for face in ("terminal", "web"):
        session = Path(shutil.copytree(route_session, tmp_path / face / route_session.name))
        viewer = ScriptedViewer()
        viewer.span = TimeRange(0.0, 14.5)
        annotation = pad_of(session, viewer)
        lines[face] = _typed_into_a_terminal(annotation, KEYS) if face == "terminal" else _posted(annotation, KEYS)
        lines[f"{face} history"] = [(c["window"], c["old"], c["new"]) for c in shown(session)["history"]]
    assert lines["terminal"] == lines["web"] and len(lines["web"]) == len(KEYS)
    assert lines["terminal history"] == lines["web history"] and len(lines["web history"]) > 4
    assert lines["web"][0].startswith("tiles on selection") and lines["web"][-1] == "bye" and "not a key" in lines["web"][3]


def _typed_into_a_terminal(annotation: Annotation, keys: list[str]) -> list[str]:
    """The terminal face's status lines for `keys` typed into a pseudo-terminal."""
    controller, pad_end = os.openpty()
    typist = threading.Thread(target=_type_once_in_cbreak, args=(controller, pad_end, "".join(keys)), daemon=True)
    typist.start()
    out = StringIO()
    with open(pad_end, encoding="utf-8", closefd=True) as terminal:
        run_pad(annotation, keys=terminal, console=Console(file=out, width=1000))
    typist.join()
    os.close(controller)
    return out.getvalue().splitlines()[2:]  # after the legend and the windows left


def _type_once_in_cbreak(controller: int, pad_end: int, text: str) -> None:
    """Type `text` once the pad has put its terminal in cbreak mode (entering it flushes what was typed before)."""
    while termios.tcgetattr(pad_end)[3] & termios.ICANON:
        time.sleep(0.01)
    os.write(controller, text.encode())


def _posted(annotation: Annotation, keys: list[str]) -> list[str]:
    with serving(annotation) as server:
        return [press(server, key)["line"] for key in keys]


def test_presses_from_many_connections_reach_the_annotation_one_at_a_time(session):
    viewer = ScriptedViewer()
    viewer.span = TimeRange(0.0, 14.5)
    annotation = pad_of(session, viewer)
    with serving(annotation) as server, ThreadPoolExecutor(8) as pool:
        outcomes = list(pool.map(lambda key: press(server, key), ["2", "3"] * 8))
    assert all(o["ok"] for o in outcomes), [o["line"] for o in outcomes if not o["ok"]]  # no key saw another's half-written state
    history = shown(session)["history"]
    assert len(history) == sum(len(o["changes"]) for o in outcomes) and len(annotation.recent) == RECENT
    assert [(c["old"], c["new"]) for c in history[4:8]] in ([("tiles", "thin_carpet")] * 4, [("thin_carpet", "tiles")] * 4)


# --- serving: the URL, q, Ctrl-C, a taken port, a failure -------------------------------


def test_serve_pad_prints_the_url_and_q_stops_it(session):
    out = StringIO()
    thread = threading.Thread(target=serve_pad, args=(pad_of(session, ScriptedViewer()),), kwargs={"port": 0, "out": out}, daemon=True)
    thread.start()
    deadline = time.monotonic() + WAIT_S
    while "\n" not in out.getvalue() and time.monotonic() < deadline:
        time.sleep(0.01)
    port = port_in(out.getvalue())
    assert out.getvalue() == f"label pad at http://127.0.0.1:{port}/ (open it in a browser; q or Ctrl-C stops it)\n"
    status, _, body = request(port, "POST", "/key", json.dumps({"key": "q"}).encode())
    assert (status, json.loads(body)["outcome"]) == (200, {"line": "bye", "ok": True, "quit": True, "changes": []})
    thread.join(WAIT_S)
    assert not thread.is_alive()
    with pytest.raises(OSError):  # nothing listens any more
        socket.create_connection(("127.0.0.1", port), timeout=WAIT_S).close()


def test_a_taken_port_is_one_line_and_a_non_zero_exit(session, monkeypatch):
    class Link:
        def close(self) -> None: ...

    monkeypatch.setattr("saeda_collect.annotate.start.start_annotation", lambda *a, **k: (pad_of(session, ScriptedViewer()), Link()))
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        refused(["annotate", session, "--web", "--port", port], [f"--port {port}", f"127.0.0.1:{port}", "--port 0"])
    refused(["annotate", session, "--web", "--port", 70000], ["--port 70000"])


def test_an_error_the_annotation_does_not_handle_stops_the_pad_and_is_raised(session):
    class FullDisk(ScriptedViewer):
        def selection(self):
            raise DiskError("/labels: no space left on the device; free some and press again")

    raised: list[Exception] = []

    def serve() -> None:
        try:
            server.run(StringIO())
        except DiskError as err:
            raised.append(err)

    with PadServer(pad_of(session, FullDisk()), 0) as server:
        thread = threading.Thread(target=serve, daemon=True)
        thread.start()
        status, _, reply = ask(server, "POST", "/key", KEY)
        assert status == 500 and reply["error"].startswith("/labels: no space left")
        thread.join(WAIT_S)
        assert not thread.is_alive() and len(raised) == 1  # serve_pad raises it: the command prints its one line


CTRL_C_SCRIPT = """
import sys
from pathlib import Path
from saeda_collect.annotate.annotation import Annotation
from saeda_collect.annotate.web import serve_pad
from saeda_collect.labels import SessionLabels
from saeda_collect.annotate.scripted import ScriptedViewer
session = Path(sys.argv[1])
serve_pad(Annotation(lambda: SessionLabels(session), SessionLabels(session).session.session_id, ScriptedViewer(), "ana"))
print("stopped", flush=True)
"""


def test_ctrl_c_stops_the_server_cleanly(session):
    process = subprocess.Popen(
        [sys.executable, "-c", CTRL_C_SCRIPT, str(session)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        port = port_in(process.stdout.readline())  # the URL is printed once the port listens
        assert request(port, "GET", "/state")[0] == 200
        process.send_signal(signal.SIGINT)
        out, err = process.communicate(timeout=WAIT_S)
    finally:
        process.kill()
    assert (process.returncode, out, err) == (0, "stopped\n", "")


def port_in(url_line: str) -> int:
    """The port of the URL the pad printed."""
    return int(url_line.split("http://127.0.0.1:")[1].split("/")[0])
