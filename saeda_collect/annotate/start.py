"""`saeda annotate` up to the first key: the target, its session, a viewer showing it, the
suggestions, and the Annotation the pad drives."""

from __future__ import annotations

import functools
import shutil
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from saeda_collect.annotate.annotation import Annotation
from saeda_collect.annotate.panel import log_labels
from saeda_collect.annotate.viewer_link import RerunViewerLink
from saeda_collect.errors import LabelError, first_line
from saeda_collect.labels import LabelTarget
from saeda_collect.review.blueprint import review_blueprint
from saeda_collect.review.recording import log_review
from saeda_collect.review.source import ReviewItem, open_review
from saeda_collect.review.suggested import log_suggestions
from saeda_collect.review.viewer import DEFAULT_PORT, ViewerError, check_viewer_can_start
from saeda_collect.suggestions import Suggestions


def open_target(target: str) -> tuple[LabelTarget, Callable[[], LabelTarget]]:
    """`target` opened for labelling (a bad TARGET is named before any viewer starts), and
    a function that opens it afresh (the annotation does, after another writer's change)."""
    from saeda_collect.dataset.labels import open_label_target  # icechunk: only where a dataset is labelled

    return open_label_target(target), functools.partial(open_label_target, target)


def pick_session(target: LabelTarget, session_id: str | None, name: str) -> str:
    ids = target.session_ids()
    if session_id is not None:
        if session_id not in ids:
            raise LabelError(f"--session {session_id}: {name} holds no such session; it holds {', '.join(ids)}")
        return session_id
    if len(ids) != 1:
        raise LabelError(f"{name} holds {len(ids)} sessions: give --session ID, one of {', '.join(ids) or 'none'}")
    return ids[0]


def connect_viewer(url: str | None) -> tuple[object, str]:
    """A ViewerClient of the viewer at `url`, or of a native viewer spawned here; ViewerError in one line."""
    from rerun.experimental import ViewerClient  # heavy: only when a viewer is used

    if url is None:
        check_viewer_can_start()
        try:
            client = ViewerClient.spawn(port=DEFAULT_PORT, hide_welcome_screen=True, executable_path=_viewer_executable())
        except (OSError, RuntimeError) as err:
            raise ViewerError(f"the Rerun viewer did not start ({first_line(err)}); start one and give --viewer URL") from err
        return client, client.url
    try:
        client = ViewerClient.connect(url)
        client.get_state()
    except ValueError as err:
        raise ViewerError(
            f"--viewer {url}: not a viewer URL ({first_line(err)}); it looks like rerun+http://127.0.0.1:{DEFAULT_PORT}/proxy"
        ) from err
    except (OSError, RuntimeError) as err:
        raise ViewerError(
            f"no Rerun viewer answers at {url} ({first_line(err)}); start one (`rerun`) or drop --viewer to spawn one"
        ) from err
    return client, url


def _viewer_executable() -> str:
    found = shutil.which("rerun") or shutil.which("rerun", path=str(Path(sys.executable).parent))
    if found is None:
        raise ViewerError("the Rerun viewer executable `rerun` is not on PATH (it comes with rerun-sdk)")
    return found


def start_annotation(
    target: str,
    *,
    session_id: str | None,
    viewer_url: str | None,
    annotator: str,
    suggest: Callable[[ReviewItem], Suggestions | None] | None = None,
) -> tuple[Annotation, RerunViewerLink]:
    """Open `target`, show its session in a viewer with the pad's panel, and return the annotation."""
    opened, reopen = open_target(target)
    sid = pick_session(opened, session_id, target)
    item = open_review(target, session_id=sid)
    suggestions = suggest(item) if suggest is not None else None
    client, url = connect_viewer(viewer_url)
    link = RerunViewerLink(client, url, sid)
    annotation = Annotation(_first_then(opened, reopen), sid, link, annotator, suggestions)
    link.rec.send_blueprint(review_blueprint(item, pad=True))

    def show(rec: Any) -> None:  # a rerun RecordingStream into the viewer
        log_review(rec, item)
        log_labels(rec, annotation)
        if suggestions is not None:
            log_suggestions(rec, suggestions)

    link.send(show)
    return annotation, link


def _first_then(first: LabelTarget, reopen: Callable[[], LabelTarget]) -> Callable[[], LabelTarget]:
    """`first` on the first call, a fresh open on every later one."""
    given = [first]
    return lambda: given.pop() if given else reopen()
