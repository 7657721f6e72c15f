"""What the trainer lends the suggestions, through entry points: the lab side never imports it.

- `saeda.window_predictors`: `predict_windows(run: str, session: SessionView) ->
  list[WindowPrediction]`, a trained run's label and confidence for every window of a
  session (saeda_model registers it).
- `saeda.label_budget`: `select_for_budget(target: str, budget: int, *, run: str | None,
  seed: int = 0) -> list[dict]` with keys "session_id", "window", "why": the windows to
  label first for a label budget.

On a lab install (no `[train]` extra) either is one line naming the extra to install.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from importlib.metadata import entry_points
from typing import Any

from saeda_collect.errors import ConfigError
from saeda_collect.session.view import SessionView
from saeda_collect.suggestions.segments import Suggestions
from saeda_collect.suggestions.suggest import WindowPrediction, suggest
from saeda_collect.windows import Span

WINDOW_PREDICTORS = "saeda.window_predictors"
LABEL_BUDGET = "saeda.label_budget"
TRAINER_PACKAGES = {"saeda_model", "torch", "sklearn", "matplotlib", "dask", "distributed"}
INSTALL = "pip install 'saeda[train]'"


def suggestions(session: SessionView, windows: Sequence[Span], *, run: str | None = None) -> Suggestions:
    """`suggest`, with the segments labelled by the trained run `run` where one is given."""
    predictions = None if run is None else predict_windows(run, session)
    return suggest(session, windows, predictions=predictions, run=run)


def predict_windows(run: str, session: SessionView) -> list[WindowPrediction]:
    """The run's prediction for every window of `session`, by the installed window predictor."""
    return _call(WINDOW_PREDICTORS, "--run (segment labels from a trained run)", run, session)


def select_for_budget(target: str, budget: int, *, run: str | None, seed: int = 0) -> list[dict[str, Any]]:
    """The `budget` windows of `target` to label first, by the installed budget selection."""
    return _call(LABEL_BUDGET, "--budget (windows to label first)", target, budget, run=run, seed=seed)


def _call(group: str, what: str, *args: Any, **kwargs: Any) -> Any:
    function = _load(group, what)
    try:
        return function(*args, **kwargs)
    except ModuleNotFoundError as err:
        if not _is_trainer(err):
            raise
        raise _missing(what, f"{err.name} is not installed") from err


def _load(group: str, what: str) -> Callable[..., Any]:
    found: Sequence[Any] = sorted(entry_points(group=group), key=lambda point: point.name)
    if not found:
        raise _missing(what, f"no {group!r} entry point is installed")
    try:
        return found[0].load()
    except ModuleNotFoundError as err:
        if not _is_trainer(err):
            raise
        raise _missing(what, f"{err.name} is not installed") from err


def _is_trainer(err: ModuleNotFoundError) -> bool:
    return (err.name or "").split(".")[0] in TRAINER_PACKAGES


def _missing(what: str, why: str) -> ConfigError:
    return ConfigError(f"saeda label suggest {what} needs the trainer's packages ({why}): {INSTALL}")
