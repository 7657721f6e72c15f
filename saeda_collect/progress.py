"""Progress of long library calls, reported without knowing who shows it.

A call that takes a while accepts `progress: Progress` and reports named tasks:

    advance = progress.task("statistics of the train split", total=n)
    advance(k)          # k more of the n done

The command line passes rich progress bars (`cli.common.progress_bars`); the
default, `SILENT`, shows nothing, so the library never prints on its own.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

Advance = Callable[[float], None]


class Progress(Protocol):
    def task(self, description: str, total: float) -> Advance:
        """Start a task of `total` units; returns the function that reports units done."""
        ...


class _Silent:
    def task(self, description: str, total: float) -> Advance:
        return lambda done: None


SILENT: Progress = _Silent()
