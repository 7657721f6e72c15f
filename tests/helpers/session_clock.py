"""Synthetic sessions stamped like real ones: every stamp between the clock's start and stop."""

from __future__ import annotations

from saeda_collect.session.writer import SessionWriter

MARGIN_S = 5.0  # room for frames a helper stamps past its nominal length (e.g. counted drops)


def backdated_start(writer: SessionWriter, seconds: float) -> int:
    """The writer's clock start, moved `seconds` (plus a margin) into the past."""
    return writer.backdate(seconds + MARGIN_S)
