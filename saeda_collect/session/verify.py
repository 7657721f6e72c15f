"""Check a session for everything a later stage relies on; return the problems found.

A problem is one line naming the sensor, array or field. An empty list means
the session is finished (complete or repaired), its label belongs to its task, its
arrays agree with each other and with the attributes, every chunk within each
array's shape is on disk (zarr would silently read a missing chunk as zeros) and
decodes, passing its crc32c checksum (sessions written since schema 1.2; older ones
have none to check), and stamps strictly increase.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import zarr

from saeda_collect.errors import SaedaError, SessionError
from saeda_collect.session import layout
from saeda_collect.session.reader import Session
from saeda_collect.session.repair import chunks_on_disk
from saeda_collect.tasks import get_task

FINISHED = (layout.STATUS_COMPLETE, layout.STATUS_REPAIRED)


def _structural_problems(session: Session, *, chunks_ahead_ok: bool = False) -> list[str]:
    """Shapes, dtypes and lengths that disagree, and (unless `chunks_ahead_ok`: arrays grown
    ahead of their chunks, as a killed capture leaves them) chunks missing on disk."""
    return [p for sensor in session.sensors for p in _guarded(session, sensor, lambda s, n: _check_arrays(s, n, chunks_ahead_ok))]


def _check_arrays(session: Session, sensor: str, chunks_ahead_ok: bool) -> list[str]:
    info = session.info(sensor)
    frames = session.frames(sensor)
    n = frames.shape[0]
    problems = []
    if tuple(frames.shape[1:]) != info.shape:
        problems.append(f"{sensor}/frames: frame shape {list(frames.shape[1:])} != sensor info shape {list(info.shape)}")
    if str(frames.dtype) != info.dtype:
        problems.append(f"{sensor}/frames: dtype {frames.dtype} != sensor info dtype {info.dtype}")
    for name in (layout.STAMPS, layout.COUNTER):
        array = session.array(sensor, name)
        if str(array.dtype) != "int64":
            problems.append(f"{sensor}/{name}: dtype {array.dtype}, expected int64")
        if array.shape[0] != n:
            problems.append(f"{sensor}/{name}: {array.shape[0]} entries but frames has {n}")
    return problems if chunks_ahead_ok else problems + _missing_chunks(session, sensor)


def _missing_chunks(session: Session, sensor: str) -> list[str]:
    problems = []
    for name in layout.ARRAYS:
        array = session.array(sensor, name)
        need = -(-array.shape[0] // array.chunks[0])
        have = chunks_on_disk(array, session.path / sensor / name)
        if have < need:
            problems.append(f"{sensor}/{name}: chunk {have} of {need} missing on disk")  # status 'recording' says to repair
    return problems


def _damaged_chunks(session: Session, sensor: str) -> list[str]:
    """Chunks that do not decode; called once `_check_arrays` found every chunk on disk."""
    problems = []
    for name in layout.ARRAYS:
        array = session.array(sensor, name)
        problems += _check_chunks(array, f"{sensor}/{name}", -(-array.shape[0] // array.chunks[0]))
    return problems


def _check_chunks(array: zarr.Array[Any], name: str, n_chunks: int) -> list[str]:
    """The first chunk of `array` that does not decode (a checksum mismatch, a damaged
    compressed block), read one chunk at a time."""
    length = array.chunks[0]
    for k in range(n_chunks):
        lo, hi = k * length, min((k + 1) * length, array.shape[0])
        try:
            array[lo:hi]
        except Exception as err:  # any codec's failure means damaged bytes
            return [
                f"{name}: chunk {k} (frames {lo}-{hi - 1}) is damaged: {type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}"
            ]
    return []


def _check_label(session: Session) -> list[str]:
    if session.label is None:
        return []
    try:
        get_task(session.task).check_label(session.label)
    except SaedaError as err:
        return [f"label: {err}"]
    return []


def _check_stamps(session: Session, sensor: str) -> list[str]:
    stamps = session.stamps_ns(sensor)
    problems = []
    steps = np.diff(stamps)
    if np.any(steps <= 0):
        first = int(np.argmax(steps <= 0)) + 1
        problems.append(f"{sensor}/stamps_ns: not strictly increasing at frame {first}")
    if stamps.size and stamps[0] < session.start_ns:
        problems.append(f"{sensor}/stamps_ns: first stamp is before the session's clock.start_monotonic_ns")
    stop = session.record.clock.stop_monotonic_ns
    if stop is not None and stamps.size and stamps[-1] > stop:
        problems.append(f"{sensor}/stamps_ns: last stamp is after clock.stop_monotonic_ns")
    return problems


def _check_stats(session: Session, sensor: str) -> list[str]:
    stats = session.record.stats.get(sensor)
    if stats is None:
        return [f"stats: no entry for sensor {sensor!r}"]
    problems = []
    if stats.frames != session.n_frames(sensor):
        problems.append(f"stats.{sensor}.frames is {stats.frames} but the arrays hold {session.n_frames(sensor)}")
    problems += [f"stats.{sensor}.gaps: gap ends ({g.end_s}) before it starts ({g.start_s})" for g in stats.gaps if g.end_s < g.start_s]
    return problems


def verify(path: str | Path, *, decode: bool = True) -> list[str]:
    """Every problem found in the session at `path` (empty when it is sound). With
    `decode=False` the chunks are only counted, not read (for a caller that decodes
    them anyway, as `dataset add` does)."""
    try:
        session = Session(path)
    except SaedaError as err:
        return [str(err)]
    problems = []
    if session.status not in FINISHED:
        problems.append(f"status is {session.status!r}, expected one of {FINISHED}; run `saeda session repair {session.path}`")
    problems += _check_label(session)
    # Each step reads only what the previous one found sound: a shape claiming more
    # chunks than the disk holds would read fill values (or allocate what it claims),
    # and stamps read from damaged chunks mean nothing.
    structural = _structural_problems(session)
    if structural:
        return problems + structural
    damaged = [p for sensor in session.sensors for p in _damaged_chunks(session, sensor)] if decode else []
    if damaged:
        return problems + damaged
    for sensor in session.sensors:
        problems += _guarded(session, sensor, lambda s, n: _check_stamps(s, n) + _check_stats(s, n))
    return problems


def open_checked(path: str | Path, *, recording_ok: bool = False) -> Session:
    """The session at `path` once verify's structural checks pass (shapes, dtypes, lengths and
    chunks on disk agree), for readers that load whole arrays: a shape claiming more rows than
    the disk holds would read fill values, or allocate what it claims (10**12 stamps: 7.28 TiB).
    With `recording_ok`, a session still marked recording (a killed capture, whose arrays
    grow ahead of their chunks) may miss its last chunks: its reader reads what is on disk."""
    session = Session(path)
    problems = _structural_problems(session, chunks_ahead_ok=recording_ok and session.status == layout.STATUS_RECORDING)
    if problems:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise SessionError(f"{session.path}: {problems[0]}{more}; see `saeda session verify {session.path}`")
    return session


def _guarded(session: Session, sensor: str, check: Callable[[Session, str], list[str]]) -> list[str]:
    """The problems `check` finds in `sensor`, or the error that stopped it as one."""
    try:
        return check(session, sensor)
    except SaedaError as err:
        return [str(err)]
    except (ValueError, RuntimeError) as err:  # a damaged chunk read without decode=True
        return [f"{sensor}: damaged data ({err})"]
