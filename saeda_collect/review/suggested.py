"""The suggested segments as a lane of their own (`suggested/segments`), above the window lanes.

Each segment shows from its start to its end as "segment k", with the run's label and
confidence where a run labelled it ("segment 2: tiles 0.93"); segments alternate two
colours so that a change point reads as a change of colour.
"""

from __future__ import annotations

import numpy as np
import rerun as rr

from saeda_collect.review import paths
from saeda_collect.suggestions import Segment, Suggestions

_COLORS = (0x4C72B0FF, 0xDD8452FF)  # two alternating colours, packed RGBA


def segment_state(k: int, segment: Segment) -> str:
    """The text segment k (from 1) shows on the lane."""
    if segment.label is None:
        return f"segment {k}"
    confidence = "" if segment.confidence is None else f" {segment.confidence:.2f}"
    return f"segment {k}: {segment.label}{confidence}"


def log_suggestions(rec: rr.RecordingStream, suggestions: Suggestions) -> None:
    """The segments on the `suggested/segments` state lane of the session_time timeline."""
    if not suggestions.segments:
        return
    values = [segment_state(k, s) for k, s in enumerate(suggestions.segments, start=1)]
    times = [s.start_s for s in suggestions.segments] + [suggestions.segments[-1].end_s]
    rec.send_columns(
        paths.SUGGESTED_SEGMENTS,
        indexes=[rr.TimeColumn(paths.TIMELINE, duration=np.asarray(times))],
        columns=rr.StateChange.columns(state=[*values, ""]),
    )  # an empty state ends the last one
    colors = np.array([_COLORS[k % 2] for k in range(len(values))], dtype=np.uint32)
    rec.log(paths.SUGGESTED_SEGMENTS, rr.StateConfiguration(values=values, labels=values, colors=colors), static=True)
