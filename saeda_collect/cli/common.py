"""What every command group shares: the app factory and one-line errors."""

from __future__ import annotations

from typing import Any

import typer
from typer.core import TyperGroup

from saeda_collect.errors import SaedaError

EXIT_ERROR = 2


class SaedaGroup(TyperGroup):
    """Turns any SaedaError, and the OSError of a full disk or a read-only or missing
    folder, into one line on stderr and a non-zero exit (outputs are written whole or
    not at all, so nothing partial is left behind)."""

    def invoke(self, ctx: Any) -> Any:
        try:
            return super().invoke(ctx)
        except SaedaError as err:
            typer.echo(f"error: {err}", err=True)
            raise typer.Exit(code=EXIT_ERROR) from None
        except OSError as err:
            typer.echo(f"error: {os_error_text(err)}", err=True)
            raise typer.Exit(code=EXIT_ERROR) from None


def os_error_text(err: OSError) -> str:
    """'FILE: reason' from an OSError (the reason alone where it names no file)."""
    reason = err.strerror or str(err)
    return f"{err.filename}: {reason}" if err.filename else reason


def make_app(help_text: str) -> typer.Typer:
    return typer.Typer(help=help_text, cls=SaedaGroup, no_args_is_help=True, pretty_exceptions_enable=False)
