"""A sweep's cells.csv read back for `--resume`, trusting nothing in it.

The file is the sweep's own record of finished fits, but it sits in a folder anyone can
edit: a duplicated row and a deleted one gave a 2-seed cell a count of 3, and junk (a
method not in the grid, a missing column, a budget `x`, random bytes) gave 51-106-line
tracebacks. Every row must be one the sweep could have written: a cell of this grid, at
most once, with numbers where numbers go. A row that is merely missing is fitted again.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Collection
from pathlib import Path
from typing import Any

from saeda_collect.errors import ConfigError

CellKey = tuple[str, str, int, int]  # (direction, method, budget, seed)
REQUIRED = ("direction", "method", "budget", "seed", "score")
OPTIONAL = ("macro_f1", "mse", "seconds", "status", "error")
STATUSES = ("ok", "failed")


def resumed_rows(path: Path, cells: Collection[CellKey]) -> list[dict[str, Any]]:
    """The finished rows of `path` (failed ones are left out: they are fitted again).
    ConfigError names the file, the row and the field of anything the sweep could not
    have written there."""
    header, records = _records(path)
    rows, seen = [], {}
    for number, record in enumerate(records, 1):
        where = f"--resume: {path} row {number}"
        row = _parse(record, header, where)
        key = (row["direction"], row["method"], row["budget"], row["seed"])
        if key not in cells:
            raise ConfigError(
                f"{where}: cell {_text(key)} is not one of this sweep's grid; fix or remove the row (a removed row is fitted again)"
            )
        if key in seen:
            raise ConfigError(f"{where}: repeats the cell {_text(key)} of row {seen[key]}; remove one of them")
        seen[key] = number
        if row.pop("status", "ok") != "failed":
            row.pop("error", None)
            rows.append(row)
    return rows


def _records(path: Path) -> tuple[list[str], list[list[str]]]:
    try:
        text = path.read_text(encoding="utf-8")
        table = list(csv.reader(io.StringIO(text, newline="")))
    except UnicodeDecodeError as err:
        raise ConfigError(
            f"--resume: {path} is not the text a sweep writes ({err.reason} at byte {err.start}); remove it to fit every cell again"
        ) from err
    except csv.Error as err:
        raise ConfigError(f"--resume: {path} is not a CSV file ({err}); remove it to fit every cell again") from err
    if not table or not table[0]:
        raise ConfigError(
            f"--resume: {path} has no header row (a sweep writes it with its first finished fit); remove it to fit every cell again"
        )
    header = table[0]
    missing = [c for c in REQUIRED if c not in header]
    unknown = sorted(set(header) - set(REQUIRED) - set(OPTIONAL))
    repeated = sorted({c for c in header if header.count(c) > 1})
    if missing:
        problem = f"lacks column {missing[0]!r}"
    elif repeated:
        problem = f"has column {repeated[0]!r} twice"
    elif unknown:
        problem = f"has column {unknown[0]!r}, which a sweep never writes"
    else:
        return header, table[1:]
    raise ConfigError(f"--resume: {path} {problem}; a sweep writes {', '.join(REQUIRED + OPTIONAL)}")


def _parse(record: list[str], header: list[str], where: str) -> dict[str, Any]:
    if len(record) != len(header):
        raise ConfigError(f"{where}: {len(record)} fields where the header has {len(header)}")
    raw = dict(zip(header, record, strict=True))
    status = raw.get("status") or "ok"
    if status not in STATUSES:
        raise ConfigError(f"{where}: status {status!r} is not one of {', '.join(STATUSES)}")
    row: dict[str, Any] = {
        "direction": _name(raw, "direction", where),
        "method": _name(raw, "method", where),
        "budget": _whole(raw, "budget", where),
        "seed": _whole(raw, "seed", where),
    }
    row["score"] = _number(raw, "score", where, required=status == "ok")
    for name in ("macro_f1", "mse", "seconds"):
        if name in raw and (value := _number(raw, name, where, required=False)) is not None:
            row[name] = value
    if "status" in raw:
        row["status"], row["error"] = status, raw.get("error", "")
    return row


def _name(raw: dict[str, str], field: str, where: str) -> str:
    if not raw[field].strip():
        raise ConfigError(f"{where}: {field} is empty")
    return raw[field]


def _whole(raw: dict[str, str], field: str, where: str) -> int:
    try:
        return int(raw[field])
    except ValueError as err:
        raise ConfigError(f"{where}: {field} {raw[field]!r} is not a whole number") from err


def _number(raw: dict[str, str], field: str, where: str, *, required: bool) -> float | None:
    """A finite number, or None for an empty cell where none is required (a failed fit's score)."""
    text = raw[field].strip()
    if not text and not required:
        return math.nan if field == "score" else None
    try:
        value = float(text)
    except ValueError as err:
        raise ConfigError(f"{where}: {field} {raw[field]!r} is not a number") from err
    if not math.isfinite(value):
        raise ConfigError(f"{where}: {field} {raw[field]!r} is not a finite number")
    return value


def _text(key: CellKey) -> str:
    direction, method, budget, seed = key
    return f"({direction}, {method}, budget {budget}, seed {seed})"
