"""A TCP proxy on 127.0.0.1 in front of a server, that can be told to stall: it then
forwards nothing more either way and answers no new connection, as a server stopped
with SIGSTOP (the kernel still accepts and acknowledges; nothing ever comes back)."""

from __future__ import annotations

import socket
import threading
from urllib.parse import urlsplit


class StallingProxy:
    def __init__(self, upstream: str) -> None:
        target = urlsplit(upstream)
        self._upstream = (target.hostname, target.port)
        self._listener = socket.create_server(("127.0.0.1", 0))
        self.url = f"http://127.0.0.1:{self._listener.getsockname()[1]}"
        self._stalled = threading.Event()
        self._closed = threading.Event()
        self._held: list[socket.socket] = []  # connections taken while stalled, kept open

    def __enter__(self) -> StallingProxy:
        threading.Thread(target=self._accept, daemon=True).start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._closed.set()
        self._listener.close()

    def stall(self) -> None:
        self._stalled.set()

    def _accept(self) -> None:
        while not self._closed.is_set():
            try:
                client, _ = self._listener.accept()
            except OSError:
                return
            if self._stalled.is_set():
                self._held.append(client)  # connected, never answered
                continue
            upstream = socket.create_connection(self._upstream)
            for a, b in ((client, upstream), (upstream, client)):
                threading.Thread(target=self._pipe, args=(a, b), daemon=True).start()

    def _pipe(self, source: socket.socket, sink: socket.socket) -> None:
        try:
            while data := source.recv(65536):
                if self._stalled.is_set():
                    self._closed.wait()  # hold the bytes, as a stopped server would
                    return
                sink.sendall(data)
        except OSError:
            pass
