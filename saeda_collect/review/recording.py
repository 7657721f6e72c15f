"""Log one session into a Rerun recording: frames, pairing, windows, capture statistics.

Everything is sent as columns (`send_columns`), a batch of frames per call, so a
5-minute session is written in a few seconds. Every entity is stamped on the
`session_time` duration timeline (seconds from session start, the seconds
`saeda label` takes); frames also carry their index on `<sensor>_frame`.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import rerun as rr

from saeda_collect.devices.hps3d.protocol import INVALID_MIN
from saeda_collect.errors import DiskError
from saeda_collect.outputs import check_free_space, written_whole
from saeda_collect.progress import SILENT, Progress
from saeda_collect.review import colormap, paths
from saeda_collect.review.blueprint import review_blueprint
from saeda_collect.review.capture_stats import log_capture_stats, log_summary
from saeda_collect.review.pairing import Pairing, default_slop_s, pair_nearest
from saeda_collect.review.segments import log_windows
from saeda_collect.review.source import ReviewItem, frame_times
from saeda_collect.review.suggested import log_suggestions
from saeda_collect.session.view import SessionView
from saeda_collect.suggestions import Suggestions
from saeda_collect.tasks import get_task

BATCH_FRAMES = 512  # frames per send_columns call: bounded memory, few calls


def write_review(
    item: ReviewItem,
    out: str | Path,
    *,
    window: int | None = None,
    slop_s: float | None = None,
    progress: Progress = SILENT,
    suggestions: Suggestions | None = None,
) -> Path:
    """Write `item` as an .rrd file at `out` (with its default blueprint, and the lane of
    `suggestions` where given); returns the path."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    check_free_space(out, "the recording", _raw_bytes(item), "about the raw frames")
    with written_whole(out) as tmp:
        try:
            with _stream(item) as rec:  # flushed and closed before the rename
                rec.save(tmp, default_blueprint=review_blueprint(item, window=window, suggested=suggestions is not None))
                log_review(rec, item, slop_s=slop_s, progress=progress)
                if suggestions is not None:
                    log_suggestions(rec, suggestions)
        except RuntimeError as err:  # Rerun's file sink died: a full disk or a lost folder
            raise DiskError(f"{out}: the recording could not be written ({err}); check the free space") from err
    return out


def _raw_bytes(item: ReviewItem) -> int:
    """The session's raw frames, about what its recording holds: Rerun's file sink on a disk
    that fills can hang the save (seen in trials) instead of failing."""
    return sum(item.session.frames(s).nbytes for s in item.session.sensors)


@contextmanager
def _stream(item: ReviewItem) -> Iterator[rr.RecordingStream]:
    """A recording stream of its own (never the global one), flushed and closed on exit."""
    rec = rr.RecordingStream(paths.APP_ID, recording_id=item.session.session_id)
    try:
        yield rec
    finally:
        rec.flush()
        rec.disconnect()


def log_review(rec: rr.RecordingStream, item: ReviewItem, *, slop_s: float | None = None, progress: Progress = SILENT) -> None:
    """Log everything a review shows into `rec` (any sink: file, memory, viewer)."""
    session = item.session
    for sensor in session.sensors:
        log_frames(rec, session, sensor, progress)
    pairing = pair_sensors(session, slop_s)
    if pairing is not None:
        log_pairing(rec, session, *pairing)
    log_windows(rec, item.windows, get_task(session.task).labels)
    log_capture_stats(rec, session)
    log_summary(rec, item, None if pairing is None else pairing[2])


def log_frames(rec: rr.RecordingStream, session: SessionView, sensor: str, progress: Progress = SILENT) -> None:
    """Every frame of `sensor`, in batches; uint16 frames are depth (mm), others power."""
    frames = session.frames(sensor)
    times = frame_times(session, sensor)
    n = int(times.size)
    if n == 0:
        return
    height, width = frames.shape[1:3]
    depth = np.dtype(frames.dtype) == np.uint16
    rec.log(paths.image(sensor), _static_image(width, height, depth), static=True)
    advance = progress.task(f"{sensor} frames", n)
    for start in range(0, n, BATCH_FRAMES):
        stop = min(n, start + BATCH_FRAMES)
        batch = np.asarray(frames[start:stop])
        buffer = mask_invalid_depth(batch) if depth else colormap_power(batch)
        indexes = [
            rr.TimeColumn(paths.TIMELINE, duration=times[start:stop]),
            rr.TimeColumn(paths.frame_timeline(sensor), sequence=np.arange(start, stop)),
        ]
        archetype = rr.DepthImage if depth else rr.Image
        rec.send_columns(
            paths.image(sensor), indexes=indexes, columns=archetype.columns(buffer=buffer.reshape(stop - start, -1).view(np.uint8))
        )
        advance(stop - start)


def _static_image(width: int, height: int, depth: bool) -> rr.DepthImage | rr.Image:
    if depth:
        fmt = rr.components.ImageFormat(width=width, height=height, channel_datatype="U16")
        return rr.DepthImage.from_fields(format=fmt, meter=1000.0, colormap="turbo")
    fmt = rr.components.ImageFormat(width=width, height=height, color_model="RGB", channel_datatype="U8")
    return rr.Image.from_fields(format=fmt)


def mask_invalid_depth(depth_mm: np.ndarray) -> np.ndarray:
    """A copy with the invalid-pixel codes (>= 65300) set to 0, which DepthImage treats as invalid."""
    out = np.array(depth_mm, dtype=np.uint16, copy=True)
    out[out >= INVALID_MIN] = 0  # 0 is what DepthImage shows as no depth
    return out


def colormap_power(power: np.ndarray) -> np.ndarray:
    """uint8 power (N, H, W) -> RGB (N, H, W, 3) through the radar colormap."""
    return colormap.LUT[np.asarray(power, dtype=np.uint8)]


def pair_sensors(session: SessionView, slop_s: float | None) -> tuple[str, str, Pairing] | None:
    """Pair the slowest sensor (radar) with the fastest (lidar); None with fewer than two sensors."""
    if len(session.sensors) < 2:
        return None
    by_rate = sorted(session.sensors, key=session.fps)
    own, other = by_rate[0], by_rate[-1]
    slop = default_slop_s(session.fps(other)) if slop_s is None else slop_s
    return own, other, pair_nearest(session.seconds(own), session.seconds(other), slop)


def log_pairing(rec: rr.RecordingStream, session: SessionView, own: str, other: str, pairing: Pairing) -> None:
    """Per `own` frame: the partner's offset, a line naming the partner, a lane while unpaired."""
    times = frame_times(session, own)
    if times.size == 0:
        return
    time = [rr.TimeColumn(paths.TIMELINE, duration=times)]
    rec.send_columns(paths.PAIR_OFFSET, indexes=time, columns=rr.Scalars.columns(scalars=pairing.offset_s * 1e3))
    text = [_pair_line(own, other, i, pairing) for i in range(times.size)]
    rec.send_columns(paths.PAIR_STATUS, indexes=time, columns=rr.TextDocument.columns(text=text))
    unpaired = pairing.partner < 0
    flips = np.flatnonzero(np.diff(unpaired.astype(np.int8), prepend=0) != 0)
    if flips.size:
        states = [f"{own} unpaired" if unpaired[i] else "" for i in flips]
        rec.send_columns(
            paths.PAIR_UNPAIRED,
            indexes=[rr.TimeColumn(paths.TIMELINE, duration=times[flips])],
            columns=rr.StateChange.columns(state=states),
        )


def _pair_line(own: str, other: str, i: int, pairing: Pairing) -> str:
    nearest, offset_ms = int(pairing.nearest[i]), pairing.nearest_offset_s[i] * 1e3
    if pairing.partner[i] >= 0:
        return f"{own} frame {i} <-> {other} frame {nearest} ({offset_ms:+.1f} ms)"
    if nearest < 0:
        return f"{own} frame {i}: UNPAIRED ({other} has no frames)"
    return f"{own} frame {i}: UNPAIRED (nearest {other} frame {nearest} is {offset_ms:+.1f} ms away, slop {pairing.slop_s * 1e3:.1f} ms)"
