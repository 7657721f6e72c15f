"""Synthetic sessions stamped like real ones: every stamp between the clock's start and stop."""

from __future__ import annotations

import time

from saeda_collect.session.writer import SessionWriter

MARGIN_S = 5.0  # room for frames a helper stamps past its nominal length (e.g. counted drops)


def backdated_start(writer: SessionWriter, seconds: float) -> int:
    """Move the writer's clock start `seconds` (plus a margin) into the past and return it,
    so frames stamped from it at their nominal rate end before `close()` stamps the stop
    (`session verify`, and so `dataset add`, refuse stamps after the stop)."""
    t0 = time.monotonic_ns() - int((seconds + MARGIN_S) * 1e9)
    writer.attrs["clock"]["start_monotonic_ns"] = t0
    return t0
