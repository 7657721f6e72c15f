"""What the lint lane (`ruff format --check`) cannot state itself: no line of the project's
Python is kept out of the formatter's hands, so the layout is the formatter's everywhere."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FORMATTER_OPT_OUT = re.compile(r"#\s*(fmt:\s*(skip|off)|yapf:\s*disable)")


def test_no_line_is_kept_from_the_formatter():
    files = [p for folder in ("saeda_collect", "saeda_model", "tests", "tools") for p in (ROOT / folder).rglob("*.py")]
    kept = [
        f"{p.relative_to(ROOT)}:{i}"
        for p in files
        for i, line in enumerate(p.read_text().splitlines(), 1)
        if FORMATTER_OPT_OUT.search(line)
    ]
    assert kept == []
    assert len(files) > 200  # the folders are where this test looks
