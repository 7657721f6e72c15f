"""The label pad as a page on 127.0.0.1, for annotators who do not use a terminal.

The page (page/: HTML, a little JS and CSS, nothing from the network) shows what the
server answers: GET /state (legend, windows left, the last status lines) and POST /key
{"key": "3"}, which presses the key on THE annotation and answers its Outcome with the
new state. Every press and read holds one lock, so the threaded server hands the
annotation one key at a time. Like the terminal face, the page holds no logic: any key
goes to the annotation, which decides.

Requests are untrusted: only 127.0.0.1 is listened on, the Host header must name it
(a rebound DNS name does not), a POST must be JSON of the page's own origin (a foreign
page can neither send that without a CORS preflight, which is never granted, nor read an
answer), bodies are small, and every answer carries a strict Content-Security-Policy.
"""

from __future__ import annotations

import contextlib
import json
import signal
import sys
import threading
from collections.abc import Iterator
from dataclasses import asdict
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from typing import Any, TextIO

from saeda_collect.annotate.annotation import Annotation, Outcome
from saeda_collect.errors import SaedaError

HOST = "127.0.0.1"
MAX_BODY = 256  # bytes: {"key": "3"} is 12
REQUEST_TIMEOUT_S = 10.0  # a client that stops sending mid-request does not hold its thread
PAGE_FILES = {"/": ("index.html", "text/html"), "/pad.js": ("pad.js", "text/javascript"), "/pad.css": ("pad.css", "text/css")}
# Scripts, styles and requests from the page's own origin only; no inline script, no
# frames, no forms, no plugins; and Trusted Types make any HTML sink (innerHTML) throw.
CSP = (
    "default-src 'none'; script-src 'self'; style-src 'self'; connect-src 'self'; base-uri 'none'; "
    "form-action 'none'; frame-ancestors 'none'; require-trusted-types-for 'script'"
)
SECURITY_HEADERS = {
    "Content-Security-Policy": CSP,
    "X-Content-Type-Options": "nosniff",
    "X-Frame-Options": "DENY",
    "Referrer-Policy": "no-referrer",
    "Cross-Origin-Opener-Policy": "same-origin",
    "Cross-Origin-Resource-Policy": "same-origin",
    "Cache-Control": "no-store",
}


class PadServerError(SaedaError, OSError):
    """The page cannot be served (its port is taken or not allowed)."""


class Refused(Exception):
    """A request the server does not serve: its HTTP status and a one-line reason."""

    def __init__(self, status: HTTPStatus, reason: str, **headers: str) -> None:
        super().__init__(reason)
        self.status, self.reason, self.headers = status, reason, headers


class PadFace:
    """The annotation behind one lock, in the JSON the page renders."""

    def __init__(self, annotation: Annotation) -> None:
        self.annotation = annotation
        self.lock = threading.Lock()
        self.stopped = False
        self.failure: SaedaError | None = None  # what ended the pad, for the command to report

    def state(self) -> dict[str, Any]:
        with self.lock:
            return self._state()

    def press(self, key: str) -> dict[str, Any]:
        """The key's Outcome and the state after it; Refused once the pad has stopped."""
        with self.lock:
            if self.stopped:
                raise Refused(HTTPStatus.CONFLICT, "the pad has stopped (q was pressed): run saeda annotate again")
            try:
                outcome = self.annotation.press(key)
            except SaedaError as err:  # the terminal pad would end here too: stop, and say why
                self.stopped, self.failure = True, err
                raise Refused(HTTPStatus.INTERNAL_SERVER_ERROR, str(err)) from err
            self.stopped = outcome.quit
            return {"outcome": outcome_json(outcome), "state": self._state()}

    def _state(self) -> dict[str, Any]:
        a = self.annotation
        return {
            "session": a.session_id,
            "annotator": a.annotator,
            "legend": [list(pair) for pair in a.legend()],
            "left": a.left(),
            "total": len(a.windows),
            "progress": a.progress(),
            "recent": list(a.recent),
            "stopped": self.stopped,
        }


def outcome_json(outcome: Outcome) -> dict[str, Any]:
    """An Outcome as JSON: its line, ok, quit and changes (session_id, window, old, new, annotator, at, note, source)."""
    return {"line": outcome.line, "ok": outcome.ok, "quit": outcome.quit, "changes": [asdict(c) for c in outcome.changes]}


class PadServer(ThreadingHTTPServer):
    """The pad's page and endpoints for `annotation` on 127.0.0.1:`port` (0: a free port)."""

    daemon_threads = True

    def __init__(self, annotation: Annotation, port: int = 0) -> None:
        self.face = PadFace(annotation)
        try:
            super().__init__((HOST, port), PadRequests)
        except (OSError, OverflowError) as err:
            reason = err.strerror if isinstance(err, OSError) and err.strerror else str(err)
            raise PadServerError(
                f"--port {port}: the label pad cannot listen on {HOST}:{port} ({reason}); give another --port, or --port 0 for a free one"
            ) from err
        self.port = self.server_address[1]
        self.hosts = {f"{HOST}:{self.port}", f"localhost:{self.port}"}

    @property
    def url(self) -> str:
        return f"http://{HOST}:{self.port}/"

    def stop_soon(self) -> None:
        """Stop serving once the answer in hand is sent (shutdown waits for serve_forever's loop)."""
        threading.Thread(target=self.shutdown, daemon=True).start()

    def run(self, out: TextIO) -> None:
        """Print the page's URL and serve until q (or Ctrl-C); a failure that stopped the pad is raised."""
        with self._ctrl_c_stops():
            print(f"label pad at {self.url} (open it in a browser; q or Ctrl-C stops it)", file=out, flush=True)
            self.serve_forever()
        if self.face.failure is not None:
            raise self.face.failure

    @contextlib.contextmanager
    def _ctrl_c_stops(self) -> Iterator[None]:
        """Ctrl-C stops serving as q does, at the loop's next poll, once the key in hand is
        written; a KeyboardInterrupt would land wherever the main thread stood (once in the
        suite the pad then took over 20 s to exit). Off the main thread (a test's server)
        Python keeps its own handler."""
        if threading.current_thread() is not threading.main_thread():
            yield
            return
        previous = signal.signal(signal.SIGINT, lambda *_: self.stop_soon())
        try:
            yield
        finally:
            signal.signal(signal.SIGINT, previous)


def serve_pad(annotation: Annotation, *, port: int = 0, out: TextIO | None = None) -> None:
    """Serve the pad for `annotation` on 127.0.0.1:`port` until q or Ctrl-C, its URL printed on `out`
    (default stdout); PadServerError where the port is taken."""
    with PadServer(annotation, port) as server:
        server.run(out or sys.stdout)


class PadRequests(BaseHTTPRequestHandler):
    """One request to the pad: the page's files, GET /state, POST /key; anything else is refused."""

    server: PadServer
    timeout = REQUEST_TIMEOUT_S
    server_version = "saeda-label-pad"
    sys_version = ""

    def do_GET(self) -> None:
        self._answer(self._get)

    def do_POST(self) -> None:
        self._answer(self._post)

    def _not_allowed(self) -> None:
        self._answer(self._refuse_method)

    do_HEAD = do_PUT = do_DELETE = do_PATCH = do_OPTIONS = do_TRACE = do_CONNECT = _not_allowed

    def _get(self) -> None:
        self._check_host()
        if self.path == "/state":
            return self._send(HTTPStatus.OK, "application/json", json.dumps(self.server.face.state()).encode())
        if self.path not in PAGE_FILES:
            raise Refused(HTTPStatus.NOT_FOUND, f"no page {self.path[:80]!r} here: the pad is at /")
        name, media_type = PAGE_FILES[self.path]
        return self._send(HTTPStatus.OK, f"{media_type}; charset=utf-8", (resources.files(__package__) / "page" / name).read_bytes())

    def _post(self) -> None:
        self._check_host()
        if self.path != "/key":
            raise Refused(HTTPStatus.NOT_FOUND, f"no endpoint {self.path[:80]!r} here: POST /key")
        self._check_origin()
        try:
            reply = self.server.face.press(key_of(self._body()))
            self._send(HTTPStatus.OK, "application/json", json.dumps(reply).encode())
        finally:
            if self.server.face.stopped:  # q, or a failure that ends the pad
                self.server.stop_soon()

    def _refuse_method(self) -> None:
        raise Refused(HTTPStatus.METHOD_NOT_ALLOWED, f"{self.command} is not served here: GET the page, POST /key", Allow="GET, POST")

    def _check_host(self) -> None:
        host = self.headers.get("Host", "")
        if host.lower() not in self.server.hosts:
            raise Refused(HTTPStatus.FORBIDDEN, f"Host {host[:80]!r} is not this pad: open {self.server.url}")

    def _check_origin(self) -> None:
        origin = self.headers.get("Origin")
        if origin is not None and origin.lower() not in {f"http://{h}" for h in self.server.hosts}:
            raise Refused(HTTPStatus.FORBIDDEN, f"Origin {origin[:80]!r} is not this pad's page: keys come from {self.server.url}")

    def _body(self) -> bytes:
        if self.headers.get_content_type() != "application/json":
            raise Refused(HTTPStatus.UNSUPPORTED_MEDIA_TYPE, "POST /key takes Content-Type: application/json")
        if "Transfer-Encoding" in self.headers:
            raise Refused(HTTPStatus.LENGTH_REQUIRED, "POST /key takes a Content-Length, not a Transfer-Encoding")
        length = self.headers.get("Content-Length")
        if length is None:
            raise Refused(HTTPStatus.LENGTH_REQUIRED, "POST /key takes a Content-Length")
        if not length.isdigit():
            raise Refused(HTTPStatus.BAD_REQUEST, f"Content-Length {length[:20]!r} is not a byte count")
        if int(length) > MAX_BODY:
            raise Refused(HTTPStatus.REQUEST_ENTITY_TOO_LARGE, f"a body of {int(length)} bytes; POST /key takes at most {MAX_BODY}")
        return self.rfile.read(int(length))

    def _answer(self, handle: Any) -> None:
        try:
            handle()
        except Refused as refused:
            self._send(refused.status, "application/json", json.dumps({"error": refused.reason}).encode(), refused.headers)

    def _send(self, status: HTTPStatus, media_type: str, body: bytes, headers: dict[str, str] | None = None) -> None:
        self.send_response(status)
        for name, value in {**SECURITY_HEADERS, "Content-Type": media_type, "Content-Length": str(len(body)), **(headers or {})}.items():
            self.send_header(name, value)
        self.end_headers()
        self.wfile.write(body)

    def send_error(self, code: int, message: str | None = None, explain: str | None = None) -> None:
        """http.server's own refusals (a bad request line, an unknown method) in the same JSON, with the same headers."""
        self.close_connection = True
        self._send(HTTPStatus(code), "application/json", json.dumps({"error": message or HTTPStatus(code).phrase}).encode())

    def log_message(self, format: str, *args: Any) -> None:  # http.server's name
        """Quiet: the pad's output is its URL line."""


def key_of(body: bytes) -> str:
    """The key of a POST /key body {"key": "3"}: one character; Refused otherwise."""
    try:
        doc = json.loads(body.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as err:
        raise Refused(HTTPStatus.BAD_REQUEST, f'the body is not JSON ({err}); send {{"key": "3"}}') from err
    if not isinstance(doc, dict) or set(doc) != {"key"} or not isinstance(doc["key"], str) or len(doc["key"]) != 1:
        raise Refused(HTTPStatus.BAD_REQUEST, f'the body must be {{"key": one character}}, not {body[:60].decode("utf-8", "replace")!r}')
    return doc["key"]
