"""Windows as segments on the timeline, readable though they overlap (5 s long, 3 s apart).

Windows are dealt onto lanes so that no two windows on one lane overlap (with
the default windowing, even ids on lane 0 and odd ids on lane 1); each lane is a
state entity showing "w<id> <label>" from the window's start to its end. A text
entity lists the window(s) under the cursor with label and quality, and a
static table lists every window with its label history.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import rerun as rr

from saeda_collect.labels.mixed import MIXED
from saeda_collect.review import paths
from saeda_collect.review.source import WindowView
from saeda_collect.tasks import label_text
from saeda_collect.windows import window_at, window_at_changes

# Qualitative palette (matplotlib tab10 without its grey), one colour per class in the task's
# order, so a class keeps its colour in every session and while it is being labelled; greys
# for windows with no class.
PALETTE = [0x1F77B4, 0xFF7F0E, 0x2CA02C, 0xD62728, 0x9467BD, 0x8C564B, 0xE377C2, 0xBCBD22, 0x17BECF]
NO_CLASS = {"unlabelled": 0x9A9A9A, MIXED: 0x5A5A5A}
_LOW_QUALITY_ALPHA = 0x50  # low-quality windows are drawn faint
LOW = "LOW QUALITY"


def window_state(w: WindowView) -> str:
    """The text a window's segment shows on its lane."""
    return f"w{w.id} {w.label}" + (f" [{LOW}]" if w.low_quality else "")


def assign_lanes(windows: list[WindowView]) -> list[list[WindowView]]:
    """Greedy interval colouring in time order: each window goes on the first lane free at its start."""
    lanes: list[list[WindowView]] = []
    for w in sorted(windows, key=lambda w: (w.start_s, w.id)):
        for lane in lanes:
            if lane[-1].end_s <= w.start_s:
                lane.append(w)
                break
        else:
            lanes.append([w])
    return lanes


def log_windows(rec: rr.RecordingStream, windows: list[WindowView], classes: Sequence[str]) -> None:
    """The lanes (coloured by `classes`, the task's in its order), the panel under the cursor and the table."""
    colors = label_colors(classes)
    for k, lane in enumerate(assign_lanes(windows)):
        _log_lane(rec, paths.window_lane(k), lane, colors)
    _log_current(rec, windows)
    rec.log(paths.WINDOWS_TABLE, rr.TextDocument(window_table(windows), media_type=rr.MediaType.MARKDOWN), static=True)


def label_colors(classes: Sequence[str]) -> dict[str, int]:
    """0xRRGGBB per label a lane may show."""
    return {**{name: PALETTE[i % len(PALETTE)] for i, name in enumerate(classes)}, **NO_CLASS}


def _log_lane(rec: rr.RecordingStream, entity: str, lane: list[WindowView], colors: dict[str, int]) -> None:
    times: list[float] = []
    states: list[str] = []
    for i, w in enumerate(lane):
        times.append(w.start_s)
        states.append(window_state(w))
        touching_next = i + 1 < len(lane) and lane[i + 1].start_s == w.end_s
        if not touching_next:
            times.append(w.end_s)
            states.append("")  # an empty state ends the segment
    rec.send_columns(
        entity, indexes=[rr.TimeColumn(paths.TIMELINE, duration=np.asarray(times))], columns=rr.StateChange.columns(state=states)
    )
    alpha = [_LOW_QUALITY_ALPHA if w.low_quality else 0xFF for w in lane]
    # packed 0xRRGGBBAA as uint32: a plain list of three ints would read as one RGB colour
    rgba = np.array([(colors.get(w.label, NO_CLASS["unlabelled"]) << 8) | a for w, a in zip(lane, alpha, strict=True)], dtype=np.uint32)
    values = [window_state(w) for w in lane]
    rec.log(entity, rr.StateConfiguration(values=values, labels=values, colors=rgba), static=True)


def _log_current(rec: rr.RecordingStream, windows: list[WindowView]) -> None:
    """From every time the answer may change, the windows under the cursor and the one
    `saeda label here` would label there (`windows.window_at` decides for both)."""
    if not windows:
        rec.log(paths.WINDOWS_CURRENT, rr.TextDocument("This session has no windows (shorter than one window?)"), static=True)
        return
    times = window_at_changes(windows)
    text = [current_text([w for w in windows if w.start_s <= t < w.end_s], window_at(windows, t)) for t in times]
    rec.send_columns(
        paths.WINDOWS_CURRENT,
        indexes=[rr.TimeColumn(paths.TIMELINE, duration=np.asarray(times))],
        columns=rr.TextDocument.columns(text=text, media_type=[rr.MediaType.MARKDOWN] * len(text)),
    )


def current_text(active: list[WindowView], chosen: WindowView | None) -> str:
    if not active or chosen is None:
        return "No window here (outside the windowed span)."
    lines = ["| window | seconds | label | quality |", "|---|---|---|---|"]
    for w in active:
        quality = f"{LOW}: {'; '.join(w.reasons)}" if w.low_quality else "ok"
        mark = " (here)" if w is chosen else ""
        lines.append(f"| **{w.id}**{mark} | {w.start_s:.3f} .. {w.end_s:.3f} | **{w.label}** | {quality} |")
    lines.append("")
    lines.append(
        f"Relabel: `saeda label here TARGET --label CLASS` (the window marked here) or `saeda label set TARGET --window {chosen.id} --label CLASS`"
    )
    return "\n".join(lines)


def window_table(windows: list[WindowView]) -> str:
    """Markdown: one row per window with its bounds, label, quality and every change of its label."""
    lines = ["| window | start s | end s | label | quality | history |", "|---|---|---|---|---|---|"]
    for w in windows:
        history = "; ".join(
            f"{label_text(c.old)} -> {label_text(c.new)} by {c.annotator} at {c.at}" + (f" ({c.note})" if c.note else "") for c in w.history
        )
        quality = f"{LOW}: {'; '.join(w.reasons)}" if w.low_quality else "ok"
        lines.append(f"| {w.id} | {w.start_s:.3f} | {w.end_s:.3f} | {w.label} | {quality} | {history or '-'} |")
    return "\n".join(lines)
