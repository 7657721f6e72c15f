"""What every command group shares: the app factory and one-line errors."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator
from typing import Any

import typer
from typer.core import TyperGroup

from saeda_collect.errors import SaedaError, StorageTimeoutError
from saeda_collect.progress import Advance, Progress

EXIT_ERROR = 2
storage_failed = False  # set once a command has failed on the dataset storage (see main.main)


class SaedaGroup(TyperGroup):
    """Turns any SaedaError, and the OSError of a full disk or a read-only or missing
    folder, into one line on stderr and a non-zero exit (outputs are written whole or
    not at all, so nothing partial is left behind)."""

    def invoke(self, ctx: Any) -> Any:
        try:
            return super().invoke(ctx)
        except SaedaError as err:
            for line in str(err).splitlines() or [""]:  # several problems (a rig file's): a line each
                typer.echo(f"error: {line}", err=True)
            if isinstance(err, StorageTimeoutError):  # its request is still in flight: leave at once (main.main)
                _storage_failed()
            raise typer.Exit(code=EXIT_ERROR) from None
        except OSError as err:
            typer.echo(f"error: {os_error_text(err)}", err=True)
            raise typer.Exit(code=EXIT_ERROR) from None
        except Exception as err:
            if not _is_storage_error(err):
                raise
            from saeda_collect.dataset.storage import error_line

            typer.echo(f"error: {error_line(err, 'dataset storage')}", err=True)
            _storage_failed()
            raise typer.Exit(code=EXIT_ERROR) from None


def _storage_failed() -> None:
    global storage_failed
    storage_failed = True


def _is_storage_error(err: Exception) -> bool:
    """An Icechunk storage failure mid-command (S3 went away): imported only where a dataset was opened."""
    icechunk = sys.modules.get("icechunk")
    return icechunk is not None and isinstance(err, icechunk.IcechunkError)


def os_error_text(err: OSError) -> str:
    """'FILE: reason' from an OSError (the reason alone where it names no file)."""
    reason = err.strerror or str(err)
    return f"{err.filename}: {reason}" if err.filename else reason


@contextlib.contextmanager
def progress_bars(enabled: bool = True) -> Iterator[Progress]:
    """Rich progress bars for a library call's tasks (saeda_collect.progress), gone when done;
    on stderr and only where it is a terminal, so output piped or captured stays clean."""
    from rich.console import Console
    from rich.progress import Progress as Bars

    console = Console(stderr=True)
    with Bars(console=console, disable=not (enabled and console.is_terminal), transient=True) as bars:
        yield _Bars(bars)


class _Bars:
    def __init__(self, bars: Any) -> None:
        self._bars = bars

    def task(self, description: str, total: float) -> Advance:
        task_id = self._bars.add_task(description, total=total)
        return lambda done: self._bars.advance(task_id, done)


def make_app(help_text: str) -> typer.Typer:
    return typer.Typer(help=help_text, cls=SaedaGroup, no_args_is_help=True, pretty_exceptions_enable=False)
