"""Label CSV files: one row per request, validated against labels.schema.json.

Columns (header row required, any order): label (required), window, or start_s
and end_s (seconds from session start), session_id (optional where the target
holds one session), note, annotator (both optional). Empty cells count as
absent. Rows are named by their line in the file, the header being line 1, as
a spreadsheet numbers them: "labels.csv row 3".
"""

from __future__ import annotations

import csv
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from saeda_collect.errors import LabelError
from saeda_collect.labels.state import SCHEMA_NAME, LabelRequest
from saeda_collect.validation import load_schema, validate

_LINE_BREAK = re.compile(r"\r\n?|\n")  # what the file's line iterator splits on (newline="")


def columns() -> tuple[str, ...]:
    """The columns a label CSV may have, as the schema lists them."""
    return tuple(load_schema(SCHEMA_NAME)["$defs"]["csv_row"]["properties"])


def read_label_csv(path: str | Path) -> list[LabelRequest]:
    """Every row of the file as a LabelRequest; LabelError/SchemaError name the row and field."""
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8-sig") as f:  # -sig: spreadsheets write a BOM
            reader = csv.DictReader(f)
            _check_header(path, reader.fieldnames)
            requests = [_request(path, _first_line(reader.line_num, raw), raw) for raw in reader]
    except OSError as err:
        raise LabelError(f"{path}: cannot read label file ({err.strerror}); check the path") from err
    except (csv.Error, UnicodeDecodeError) as err:
        raise LabelError(f"{path}: not a readable CSV file ({err}); save it as UTF-8 CSV") from err
    if not requests:
        raise LabelError(f"{path}: no rows under the header; nothing to label")
    return requests


def _check_header(path: Path, fieldnames: Sequence[str] | None) -> None:
    if not fieldnames:
        raise LabelError(f"{path}: empty file; expected a header row with columns {', '.join(columns())}")
    unknown = [name for name in fieldnames if name not in columns()]
    if unknown:
        raise LabelError(f"{path}: unknown column {unknown[0]!r}; expected columns among {', '.join(columns())}")
    repeated = next((name for i, name in enumerate(fieldnames) if name in fieldnames[:i]), None)
    if repeated is not None:  # csv keeps the last of two cells under one name: the first would be lost unread
        raise LabelError(f"{path}: column {repeated!r} appears twice in the header; keep one")
    if "label" not in fieldnames:
        raise LabelError(f"{path}: no 'label' column; every row needs a label")


def _first_line(last: int, raw: dict[str | None, Any]) -> int:
    """The line a row starts on: a quoted cell may hold line breaks (csv counts up to the row's last line)."""
    return last - sum(len(_LINE_BREAK.findall(v)) for v in raw.values() if isinstance(v, str))


def _request(path: Path, line: int, raw: dict[str | None, Any]) -> LabelRequest:
    source = f"{path.name} row {line}"
    if None in raw:
        raise LabelError(f"{source}: more cells than the header has columns")
    row = {k: _cell(k, v.strip()) for k, v in raw.items() if k is not None and v is not None and v.strip()}
    validate(row, SCHEMA_NAME, source)
    return LabelRequest(
        label=row["label"],
        session_id=row.get("session_id"),
        window=row.get("window"),
        start_s=row.get("start_s"),
        end_s=row.get("end_s"),
        note=row.get("note", ""),
        source=source,
        annotator=row.get("annotator"),
    )


def _cell(column: str, text: str) -> Any:
    """Typed value of a cell; text that does not parse is kept, for the schema to name it."""
    try:
        if column == "window":
            return int(text)
        if column in ("start_s", "end_s"):
            return float(text)
    except ValueError:
        pass
    return text
