"""Method settings and views from command-line text (KEY=VALUE, METHOD.KEY=VALUE, HxW),
for the trainer's commands and the tools alike."""

from __future__ import annotations

import json
from typing import Any

from saeda_collect.errors import ConfigError
from saeda_model.transform import ViewSpec, parse_size


def parse_params(items: list[str]) -> dict[str, Any]:
    """['beta=0.5', 'mmd="global"'] -> {'beta': 0.5, 'mmd': 'global'} (bare words are strings)."""
    params: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"--param {item!r}: write KEY=VALUE, e.g. --param beta=0.5")
        try:
            params[key.strip()] = json.loads(value)
        except json.JSONDecodeError:
            params[key.strip()] = value
    return params


def parse_method_params(items: list[str]) -> dict[str, dict[str, Any]]:
    """['saeda.lr=1e-3'] -> {'saeda': {'lr': 0.001}} (settings of one method in a sweep)."""
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        method, sep, rest = item.partition(".")
        if not sep or not method:
            raise ConfigError(f"--param {item!r}: write METHOD.KEY=VALUE, e.g. --param saeda.lr=1e-3")
        out.setdefault(method, {}).update(parse_params([rest]))
    return out


def view_spec(view: str, size: str | None) -> ViewSpec:
    """--view and --size as the window transform's view."""
    return ViewSpec(view, parse_size(size))
