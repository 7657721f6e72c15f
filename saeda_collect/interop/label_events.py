"""Window labels as time-range events: `foxglove.Event` messages (docs/decisions.md, D-10, says why).

Export writes one event per labelled window: its start and end on the recording's clock,
and metadata `label` (the window's label) and `window` (its id). Import reads events of
the map's `[labels]` topic back as label requests over the same time ranges, through
the labels API (so every change keeps its history).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from foxglove_schemas_protobuf.Event_pb2 import Event
from foxglove_schemas_protobuf.KeyValuePair_pb2 import KeyValuePair
from google.protobuf.timestamp_pb2 import Timestamp

from saeda_collect.errors import LabelError
from saeda_collect.interop.importmap import LabelsMap
from saeda_collect.interop.messages import MessageError, time_ns
from saeda_collect.labels import LabelRequest, LabelState, SessionLabels, plan_changes, save_session_labels, set_labels
from saeda_collect.session.reader import Session

LABEL_KEY = "label"
MAX_LABEL_CHARS = 128
IMPORTER = "saeda session import"  # the annotator of labels read from a recording


@dataclass(frozen=True)
class LabelEvent:
    start_ns: int
    end_ns: int
    label: str


def timestamp(ns: int) -> Timestamp:
    return Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)


def window_event(start_ns: int, end_ns: int, label: str, window: int) -> Event:
    """The foxglove.Event of one labelled window."""
    metadata = [KeyValuePair(key=LABEL_KEY, value=label), KeyValuePair(key="window", value=str(window))]
    return Event(start_time=timestamp(start_ns), end_time=timestamp(end_ns), metadata=metadata)


def label_event(message: Any, key: str) -> LabelEvent:
    """The time range and label of one decoded foxglove.Event (protobuf or JSON); MessageError says why not."""
    get = (lambda m, name: m[name]) if isinstance(message, dict) else getattr
    try:
        start, end = time_ns(get(message, "start_time")), time_ns(get(message, "end_time"))
        pairs = {get(kv, "key"): get(kv, "value") for kv in get(message, "metadata")}
    except (AttributeError, KeyError, TypeError) as err:
        raise MessageError(f"not a foxglove.Event ({type(err).__name__}: {err})") from None
    label = pairs.get(key)
    if start is None or end is None or not isinstance(label, str) or not 0 < len(label) <= MAX_LABEL_CHARS:
        raise MessageError(f"an event without a start, an end or a metadata {key!r} of 1-{MAX_LABEL_CHARS} characters")
    return LabelEvent(start, end, label)


def apply_label_events(session_path: Path, events: list[LabelEvent], labels: LabelsMap, start_ns: int, source: str) -> list[str]:
    """Label the windows of the session at `session_path` (clock starting at `start_ns`) from
    `events`, under the map's windowing, through the labels API; returns a warning per
    event that labels no window (outside the session, or a label not in the task)."""
    session = Session(session_path)
    save_session_labels(session, LabelState(default=session.label, window_params=labels.window_params))
    target = SessionLabels(session_path)
    sid = session.session_id
    requests, warnings = [], []
    for i, event in enumerate(events):
        request = LabelRequest(
            event.label, start_s=(event.start_ns - start_ns) / 1e9, end_s=(event.end_ns - start_ns) / 1e9, source=f"{source} event {i}"
        )
        try:
            plan_changes(target.task, {sid: target.windows(sid)}, {sid: target.state(sid)}, [request], IMPORTER)
            requests.append(request)
        except LabelError as err:
            warnings.append(f"labels ({labels.topic!r}): {err}")
    if requests:
        set_labels(target, requests, IMPORTER, f"labels imported from {source}")
    return warnings
