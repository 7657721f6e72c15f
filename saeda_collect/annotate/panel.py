"""What the viewer shows of an annotation, logged again after every key: the window lanes
with the new labels and the pad's panel (its keys, the status, the last changes)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import rerun as rr

from saeda_collect.review import paths
from saeda_collect.review.segments import log_windows
from saeda_collect.review.source import window_views

if TYPE_CHECKING:
    from saeda_collect.annotate.annotation import Annotation


def log_labels(rec: rr.RecordingStream, annotation: Annotation) -> None:
    """The lanes, the window panels and the pad panel as the annotation now has them."""
    state = annotation.target.state(annotation.session_id)
    log_windows(rec, window_views(annotation.windows, state), annotation.target.task.labels)
    rec.log(paths.PAD, rr.TextDocument(pad_text(annotation), media_type=rr.MediaType.MARKDOWN), static=True)


def pad_text(annotation: Annotation) -> str:
    """Markdown: the keys, how many windows are left, and the last status lines."""
    keys = " · ".join(f"**{key}** {meaning}" for key, meaning in annotation.legend())
    lines = [f"Label pad for **{annotation.session_id}** by {annotation.annotator}", "", keys, "", annotation.progress(), ""]
    lines += [f"- {line}" for line in reversed(annotation.recent)] or ["- drag a range in the time panel, then press a class key"]
    return "\n".join(lines)
