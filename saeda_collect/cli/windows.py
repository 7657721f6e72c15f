"""`saeda session windows PATH`: placeholder until the curation issue lands."""

import typer


def register(session_app: typer.Typer) -> None:
    """Add the `windows` command to the `session` group."""
