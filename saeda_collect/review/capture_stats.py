"""Capture statistics as time series and markers: frame rate, drops, gaps, events, totals.

Frame rate comes from the arrival stamps (frames per 1 s bin, so a gap shows as
a dip to 0); device drops from jumps of the device counter. Gaps are state
lanes from start to end; events (unplug, reconnect, ...) are text-log markers
at their instant. CRC errors and queue drops are totals only (the session keeps
no instants for them): they are in the summary.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import rerun as rr

from saeda_collect.records.session import Gap, SessionEvent
from saeda_collect.review import paths
from saeda_collect.review.pairing import Pairing
from saeda_collect.review.source import ReviewItem, frame_times
from saeda_collect.session.view import SessionView
from saeda_collect.tasks import label_text

RATE_BIN_S = 1.0
_WARN_KINDS = {"unplug", "gap", "disk_full", "error", "timeout", "stop_failed", "close_failed"}


def log_capture_stats(rec: rr.RecordingStream, session: SessionView) -> None:
    for sensor in session.sensors:
        seconds = np.asarray(session.seconds(sensor), dtype=np.float64)
        if seconds.size:
            _log_rate(rec, sensor, seconds)
            _log_drops(rec, sensor, frame_times(session, sensor), np.asarray(session.counter(sensor)))
        _log_gaps(rec, sensor, session.stats(sensor).gaps)
    _log_events(rec, session.events)


def frame_rate(seconds: np.ndarray, bin_s: float = RATE_BIN_S) -> tuple[np.ndarray, np.ndarray]:
    """(bin end times, frames per second in each bin) over [first frame, last frame]."""
    edges = np.arange(seconds[0], seconds[-1] + bin_s, bin_s)
    if edges.size < 2:
        return np.asarray([seconds[-1]]), np.asarray([float(seconds.size)])
    counts, _ = np.histogram(seconds, bins=edges)
    return edges[1:], counts / bin_s


def _log_rate(rec: rr.RecordingStream, sensor: str, seconds: np.ndarray) -> None:
    t, rate = frame_rate(seconds)
    rec.send_columns(paths.fps(sensor), indexes=[rr.TimeColumn(paths.TIMELINE, duration=t)], columns=rr.Scalars.columns(scalars=rate))


def _log_drops(rec: rr.RecordingStream, sensor: str, times: np.ndarray, counter: np.ndarray) -> None:
    # A counter that jumps by k + 1 between two frames lost k frames on the device.
    lost = np.clip(np.diff(counter, prepend=counter[:1]) - 1, 0, None)
    rec.send_columns(
        paths.device_drops(sensor),
        indexes=[rr.TimeColumn(paths.TIMELINE, duration=times)],
        columns=rr.Scalars.columns(scalars=np.cumsum(lost)),
    )


def _log_gaps(rec: rr.RecordingStream, sensor: str, gaps: Sequence[Gap]) -> None:
    if not gaps:
        return
    times, states = [], []
    for gap in sorted(gaps, key=lambda g: g.start_s):
        times += [gap.start_s, gap.end_s]
        reason = gap.reason or "no reason recorded"
        states += [f"{sensor} gap: {reason}", ""]
    rec.send_columns(
        paths.gaps(sensor),
        indexes=[rr.TimeColumn(paths.TIMELINE, duration=np.asarray(times))],
        columns=rr.StateChange.columns(state=states),
    )


def _log_events(rec: rr.RecordingStream, events: Sequence[SessionEvent]) -> None:
    by_sensor: dict[str, list[SessionEvent]] = {}
    for event in sorted(events, key=lambda e: e.t_s):
        by_sensor.setdefault(event.sensor or "session", []).append(event)
    for sensor, items in by_sensor.items():
        text = [f"{e.kind}: {e.detail}" if e.detail else e.kind for e in items]
        level = [rr.TextLogLevel.WARN if e.kind in _WARN_KINDS else rr.TextLogLevel.INFO for e in items]
        rec.send_columns(
            paths.events(sensor),
            indexes=[rr.TimeColumn(paths.TIMELINE, duration=np.asarray([e.t_s for e in items], dtype=np.float64))],
            columns=rr.TextLog.columns(text=text, level=level),
        )


def summary_text(item: ReviewItem, pairing: Pairing | None) -> str:
    """Markdown: which session, from where, and its capture totals per sensor."""
    s = item.session
    lines = [f"## {s.session_id}", f"task **{s.task}**, captured as **{label_text(s.label)}**, from {item.origin}", ""]
    lines += ["| sensor | frames | fps | device drops | queue drops | CRC errors | gaps |", "|---|---|---|---|---|---|---|"]
    for sensor in s.sensors:
        st = s.stats(sensor)
        lines.append(
            f"| {sensor} | {s.n_frames(sensor)} | {s.fps(sensor):g} | {st.device_drops} | "
            f"{st.queue_drops} | {st.crc_errors} | {len(st.gaps)} |"
        )
    if pairing is not None:
        n = pairing.partner.size
        lines += [
            "",
            f"pairing: {pairing.n_paired} of {n} frames paired within {pairing.slop_s * 1e3:.1f} ms, {n - pairing.n_paired} unpaired",
        ]
    low = sum(w.low_quality for w in item.windows)
    lines += ["", f"{len(item.windows)} windows, {low} low quality; {len(s.events)} events"]
    if item.others:
        lines += ["", "Other sessions in this target (show one with `--session ID`):", *[f"- {o}" for o in item.others]]
    return "\n".join(lines)


def log_summary(rec: rr.RecordingStream, item: ReviewItem, pairing: Pairing | None) -> None:
    rec.log(paths.SUMMARY, rr.TextDocument(summary_text(item, pairing), media_type=rr.MediaType.MARKDOWN), static=True)
