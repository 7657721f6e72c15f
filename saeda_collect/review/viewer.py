"""Show a review in the native Rerun viewer, or say in one line why it cannot start.

`rr.spawn` on a machine with no display starts a viewer that dies at once and
then leaves the SDK retrying a connection for seconds; so the display and the
viewer executable are checked first, and the port after spawning.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import sys
from collections.abc import Mapping
from pathlib import Path

import rerun as rr

from saeda_collect.errors import SaedaError
from saeda_collect.progress import SILENT, Progress
from saeda_collect.review import paths
from saeda_collect.review.blueprint import review_blueprint
from saeda_collect.review.recording import log_review
from saeda_collect.review.source import ReviewItem
from saeda_collect.review.suggested import log_suggestions
from saeda_collect.suggestions import Suggestions

DEFAULT_PORT = 9876
_DISPLAY_VARS = ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET")


class ViewerError(SaedaError, RuntimeError):
    """The native Rerun viewer cannot start here."""


def _fallback() -> str:
    return "write a file instead with `--out review.rrd` and open it where there is a screen: `rerun review.rrd`"


def check_viewer_can_start(env: Mapping[str, str] | None = None, platform: str = sys.platform) -> None:
    """Raise ViewerError if no viewer window could open: no display (Linux) or no `rerun` executable."""
    env = os.environ if env is None else env
    if platform.startswith("linux") and not any(env.get(v) for v in _DISPLAY_VARS):
        raise ViewerError(f"no display for the Rerun viewer (DISPLAY and WAYLAND_DISPLAY are unset); {_fallback()}")
    if _viewer_executable(env) is None:
        raise ViewerError(f"the Rerun viewer executable `rerun` is not on PATH (it comes with rerun-sdk); {_fallback()}")


def _viewer_executable(env: Mapping[str, str]) -> str | None:
    # The viewer ships in the same environment's bin/ as this interpreter, which may not be on PATH.
    return shutil.which("rerun", path=env.get("PATH")) or shutil.which("rerun", path=str(Path(sys.executable).parent))


def _listening(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(1.0)
        return s.connect_ex(("127.0.0.1", port)) == 0


def spawn_review(
    item: ReviewItem,
    *,
    window: int | None = None,
    slop_s: float | None = None,
    port: int = DEFAULT_PORT,
    progress: Progress = SILENT,
    suggestions: Suggestions | None = None,
) -> None:
    """Spawn a native viewer and stream the review into it (with the lane of `suggestions` where given)."""
    check_viewer_can_start()
    if shutil.which("rerun") is None:  # rr.spawn looks the viewer up on PATH only
        exe = str(_viewer_executable(os.environ))
        os.environ["PATH"] = os.pathsep.join([str(Path(exe).parent), os.environ.get("PATH", "")])
    blueprint = review_blueprint(item, window=window, suggested=suggestions is not None)  # raises on a bad window id before anything starts
    rec = rr.RecordingStream(paths.APP_ID, recording_id=item.session.session_id)
    try:
        rec.spawn(port=port, default_blueprint=blueprint)
        if not _listening(port):
            raise ViewerError(f"the Rerun viewer did not start listening on port {port}; {_fallback()}")
        log_review(rec, item, slop_s=slop_s, progress=progress)
        if suggestions is not None:
            log_suggestions(rec, suggestions)
        rec.flush()
    except RuntimeError as err:  # the SDK's own error when the viewer goes away mid-stream
        if isinstance(err, ViewerError):
            raise
        raise ViewerError(f"the Rerun viewer closed the connection ({str(err).splitlines()[0]}); {_fallback()}") from err
    finally:
        with contextlib.suppress(RuntimeError):  # closing a dead connection only repeats the error
            rec.disconnect()
