"""The label pad in a terminal: one key at a time (no Enter), one status line per key."""

from __future__ import annotations

import contextlib
import sys
import termios
import tty
from collections.abc import Iterator
from typing import TextIO

from rich.console import Console

from saeda_collect.annotate.annotation import Annotation
from saeda_collect.errors import LabelError

EOF_KEYS = ("", "\x04")  # end of input, Ctrl-D


@contextlib.contextmanager
def single_keys(stream: TextIO) -> Iterator[None]:
    """The terminal hands over each key as it is typed (cbreak: Ctrl-C still interrupts)."""
    fd = stream.fileno()
    before = termios.tcgetattr(fd)
    tty.setcbreak(fd)
    try:
        yield
    finally:
        termios.tcsetattr(fd, termios.TCSADRAIN, before)


def run_pad(annotation: Annotation, *, keys: TextIO = sys.stdin, console: Console | None = None) -> None:
    """Read keys from the terminal `keys` until q (or end of input) and press them."""
    if not keys.isatty():
        raise LabelError("the label pad reads single keys from a terminal, and stdin is not one: run it in a terminal, or add --web")
    console = console or Console(highlight=False)
    console.print("  ".join(f"[bold]{key}[/] {meaning}" for key, meaning in annotation.legend()), soft_wrap=True)
    console.print(annotation.progress(), markup=False, soft_wrap=True)
    with single_keys(keys), contextlib.suppress(KeyboardInterrupt):
        while (key := keys.read(1)) not in EOF_KEYS:
            if key.isspace():
                continue
            outcome = annotation.press(key)
            console.print(outcome.line, style=None if outcome.ok else "red", markup=False, soft_wrap=True)
            if outcome.quit:
                break
