"""The one set of checks a field of a stored document goes through when it is parsed.

Every record (records/session.py, records/dataset.py, saeda_model's run config and window
transform, a checkpoint's fitted state) reads its fields through these, so each refusal is
one line naming the document and the field, whatever the document. `error` is the
SaedaError subclass the caller's layer raises (SessionError, DatasetError, ModelError).
"""

from __future__ import annotations

import reprlib
import sys
from collections.abc import Sequence
from typing import Any

from saeda_collect.errors import SaedaError

ErrorType = type[SaedaError]


def is_a(value: Any, kind: type) -> bool:
    """isinstance, except that a bool is no number and an int is a float."""
    if isinstance(value, bool) and kind is not bool:
        return False
    return isinstance(value, (int, float) if kind is float else kind)


def mapping(value: Any, field: str, error: ErrorType) -> dict[str, Any]:
    """A JSON object (every stored document loads as dicts)."""
    if not isinstance(value, dict):
        raise error(f"{field}: {reprlib.repr(value)}, expected a dict")
    return value


def number(value: Any, field: str, error: ErrorType, *, positive: bool = False, integer: bool = False) -> Any:
    """A finite number (an int if `integer`, else as a float; > 0 if `positive`)."""
    # abs(v) <= max float refuses NaN, inf and ints too large for a float alike
    if not is_a(value, int if integer else float) or not abs(value) <= sys.float_info.max or (positive and value <= 0):
        raise error(f"{field}: {reprlib.repr(value)}, expected a finite {'integer' if integer else 'number'}{' > 0' if positive else ''}")
    return value if integer else float(value)


def text(value: Any, field: str, error: ErrorType, *, expected: str = "a string") -> str:
    if not isinstance(value, str):
        raise error(f"{field}: {reprlib.repr(value)}, expected {expected}")
    return value


def list_of(values: Any, kind: type, field: str, error: ErrorType, *, expected: str) -> tuple[Any, ...]:
    """A list whose every item is a `kind` (as `is_a` has it), as a tuple."""
    if not (isinstance(values, list) and all(is_a(v, kind) for v in values)):
        raise error(f"{field}: {reprlib.repr(values)}, expected {expected}")
    return tuple(values)


def finite_list(values: Any, field: str, error: ErrorType, n: int) -> tuple[float, ...]:
    """A list of `n` finite numbers, as floats."""
    if not (isinstance(values, list) and len(values) == n and all(is_a(v, float) and abs(v) <= sys.float_info.max for v in values)):
        raise error(f"{field}: {reprlib.repr(values)}, expected {n} finite number(s)")
    return tuple(float(v) for v in values)


def sides(value: Any, n: int, field: str, error: ErrorType, *, low: int, high: int) -> tuple[int, ...]:
    """`n` integers from `low` to `high` (a frame shape, an image size)."""
    if not (isinstance(value, list | tuple) and len(value) == n and all(is_a(v, int) and low <= v <= high for v in value)):
        raise error(f"{field}: {reprlib.repr(value)}, expected {n} integers from {low} to {high}")
    return tuple(int(v) for v in value)


def same_length(field: str, error: ErrorType, **lists: Sequence[Any]) -> None:
    """Lists of one document that run side by side (windows and their splits) must be as long."""
    lengths = {name: len(values) for name, values in lists.items()}
    if len(set(lengths.values())) > 1:
        said = ", ".join(f"{n} {name}" for name, n in lengths.items())
        raise error(f"{field}: {said}; one per window expected, the document is damaged")
