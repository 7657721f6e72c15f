"""The trainer's commands (`train`, `evaluate`, `predict`, `sweep`, `demo`), added to `saeda`
through the `saeda.commands` entry point (pyproject.toml), which saeda_collect's CLI
loads: the lab side never imports the trainer.

Importing this needs none of the trainer's packages, so `saeda --help` lists every
command on a lab install too; a trainer command run there says which extra to install.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import typer

from saeda_collect.errors import ConfigError
from saeda_model.cli.commands import evaluate_command, predict_command, sweep_command, train_command
from saeda_model.cli.demo import demo

TRAINER_PACKAGES = {"torch", "sklearn", "matplotlib", "dask", "distributed"}
COMMANDS = {"train": train_command, "evaluate": evaluate_command, "predict": predict_command, "sweep": sweep_command, "demo": demo}


def register(app: typer.Typer) -> None:
    """Add the trainer's commands to the root app."""
    for name, command in COMMANDS.items():
        app.command(name)(needs_train_extra(name, command))


def needs_train_extra(name: str, command: Callable[..., Any]) -> Callable[..., Any]:
    """`command`, whose missing trainer package becomes one line naming the extra."""

    @functools.wraps(command)
    def run(*args: Any, **kwargs: Any) -> Any:
        try:
            return command(*args, **kwargs)
        except ModuleNotFoundError as err:
            if (err.name or "").split(".")[0] not in TRAINER_PACKAGES:
                raise
            raise ConfigError(
                f"saeda {name} needs the trainer's packages ({err.name} is not installed): pip install 'saeda[train]'"
            ) from err

    return run
