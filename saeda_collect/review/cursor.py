"""The window under the native viewer's time cursor, and labelling it.

The Rerun viewer cannot write labels back, but it can be asked where its time
cursor is (`rerun.experimental.ViewerClient.get_state`). A review recording is
written with application id `saeda_review` and the session id as its recording
id, and its duration timeline is `session_time` (seconds from session start).
So the cursor names a session and a time, `window_at` turns the time into a
window, and `set_labels` labels it with its history kept, like every labeller.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol
from urllib.parse import parse_qs, urlsplit

from saeda_collect.errors import LabelError, first_line
from saeda_collect.labels import LabelChange, LabelRequest, LabelTarget, set_labels
from saeda_collect.review import paths
from saeda_collect.review.viewer import DEFAULT_PORT, ViewerError
from saeda_collect.windows import Window, window_at

DEFAULT_VIEWER_URL = f"rerun+http://127.0.0.1:{DEFAULT_PORT}/proxy"  # where `saeda review --spawn` listens
_START_FIRST = "start one with `saeda review TARGET --spawn` first (or give --viewer URL)"
SOURCE_CURSOR = "viewer cursor"


class RecordingLike(Protocol):
    """What is read of one recording in `ViewerState.recordings`."""

    store_id: str
    location: str
    current_timeline: str | None
    current_time: int | None  # ns on a duration timeline


class ViewerStateLike(Protocol):
    """What is read of `rerun.experimental.ViewerState`."""

    active_recording: str | None
    recordings: Sequence[Any]  # of RecordingLike


@dataclass(frozen=True)
class Cursor:
    """Where the viewer's time cursor is: the session it shows (None where the recording
    does not say) and the seconds from session start."""

    session_id: str | None
    t_s: float
    recording: str  # the viewer's store id, for messages


def read_viewer_state(url: str = DEFAULT_VIEWER_URL) -> ViewerStateLike:
    """Ask the viewer at `url` what it shows; ViewerError in one line where none answers."""
    from rerun.experimental import ViewerClient  # heavy: only when a viewer is asked

    try:
        return ViewerClient.connect(url).get_state()
    except ValueError as err:
        raise ViewerError(f"--viewer {url}: not a viewer URL ({first_line(err)}); it looks like {DEFAULT_VIEWER_URL}") from err
    except (OSError, RuntimeError) as err:  # ConnectionError where nothing listens, RuntimeError on a timeout
        raise ViewerError(f"no Rerun viewer answers at {url} ({first_line(err)}); {_START_FIRST}") from err


def shown_recording(state: ViewerStateLike, url: str) -> RecordingLike:
    """The recording on screen: the active one, else the only one open."""
    recordings = list(state.recordings)
    if not recordings:
        raise ViewerError(f"the Rerun viewer at {url} has no recording open; stream one into it with `saeda review TARGET --spawn`")
    active = [r for r in recordings if r.store_id == state.active_recording]
    if active:
        return active[0]
    if len(recordings) == 1:
        return recordings[0]
    raise ViewerError(f"the Rerun viewer at {url} has {len(recordings)} recordings open and none is active; click the one to label")


def recording_session(recording: RecordingLike) -> str | None:
    """The session id of a review recording (its recording id), or None for any other recording."""
    query = parse_qs(urlsplit(recording.location).query)
    app_id, rec_id = query.get("app_id", [None])[0], query.get("recording_id", [None])[0]
    if app_id is None or rec_id is None:  # no location: the store id reads "Recording:<app id>:<recording id>"
        parts = recording.store_id.split(":", 2)
        app_id, rec_id = (parts[1], parts[2]) if len(parts) == 3 else (None, None)
    return rec_id if app_id == paths.APP_ID else None


def read_cursor(state: ViewerStateLike, url: str = DEFAULT_VIEWER_URL) -> Cursor:
    """The shown session and the cursor's seconds on `session_time`; ViewerError where the
    cursor is unset or sits on another timeline (a frame index is not a time)."""
    recording = shown_recording(state, url)
    if recording.current_timeline is None or recording.current_time is None:
        raise ViewerError(
            f"the Rerun viewer at {url} has no time cursor on {recording.store_id}; pick the {paths.TIMELINE} timeline and move the cursor"
        )
    if recording.current_timeline != paths.TIMELINE:
        raise ViewerError(
            f"the viewer's time cursor is on timeline {recording.current_timeline!r}, not {paths.TIMELINE!r}; "
            f"pick {paths.TIMELINE} in the viewer's timeline panel and try again"
        )
    return Cursor(recording_session(recording), recording.current_time / 1e9, recording.store_id)


def cursor_session(cursor: Cursor, given: str | None, session_ids: Sequence[str], target: str) -> str:
    """The session to label: the one the viewer shows, checked against --session and the target."""
    if cursor.session_id is not None:
        if given is not None and given != cursor.session_id:
            raise LabelError(f"--session {given} but the viewer shows session {cursor.session_id}; drop --session or review {given}")
        if cursor.session_id not in session_ids:
            raise LabelError(f"the viewer shows session {cursor.session_id}, which {target} does not hold; give the TARGET you reviewed")
        return cursor.session_id
    if given is not None:
        if given not in session_ids:
            raise LabelError(f"--session {given}: {target} holds no such session; see `saeda label show {target}`")
        return given
    if len(session_ids) == 1:
        return session_ids[0]
    raise LabelError(f"the viewer's recording {cursor.recording} names no session and {target} holds {len(session_ids)}; give --session ID")


def window_under(cursor: Cursor, windows: list[Window], session_id: str) -> Window:
    """The window under the cursor (of overlapping ones, the one whose middle is nearest)."""
    window = window_at(windows, cursor.t_s)
    if window is None:
        span = f"its windows cover {windows[0].start_s:.3f} .. {windows[-1].end_s:.3f} s" if windows else "it has no windows"
        raise LabelError(f"no window of session {session_id} lies under the cursor at {cursor.t_s:.3f} s; {span}: move the cursor onto one")
    return window


@dataclass(frozen=True)
class CursorLabel:
    """What labelling under the cursor did: the session, the window, the cursor time, and the change (None: already so)."""

    session_id: str
    window: Window
    t_s: float
    change: LabelChange | None


def label_under_cursor(
    target: LabelTarget,
    cursor: Cursor,
    label: str,
    annotator: str,
    *,
    session_id: str | None = None,
    note: str = "",
    target_name: str = "TARGET",
) -> CursorLabel:
    """Label the window under `cursor` through `set_labels` (history kept; source names the cursor time)."""
    sid = cursor_session(cursor, session_id, target.session_ids(), target_name)
    window = window_under(cursor, target.windows(sid), sid)
    request = LabelRequest(label, session_id=sid, window=window.id, note=note, source=f"{SOURCE_CURSOR} at {cursor.t_s:.3f} s")
    changes = set_labels(target, [request], annotator, message=f"label window {window.id} of {sid} under the viewer cursor by {annotator}")
    return CursorLabel(sid, window, cursor.t_s, (changes.get(sid) or [None])[0])
