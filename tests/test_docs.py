"""The documents that code relies on: numbered decisions (docs/decisions.md) and the
README's measured figures, rewritten by tools/make_results.py."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DECISIONS = ROOT / "docs" / "decisions.md"
ENTRY = re.compile(r"^## (D-\d\d) (\d{4}-\d\d-\d\d): \S", re.M)
CITATION = re.compile(r"\bD-\d\d\b")


def code_files() -> list[Path]:
    """Every Python file that may cite a decision (this checker's own examples aside)."""
    files = [p for folder in ("saeda_collect", "saeda_model", "tests", "tools") for p in (ROOT / folder).rglob("*.py")]
    return [p for p in files if p != Path(__file__).resolve()]


def test_decisions_are_numbered_in_date_order_without_gaps():
    text = DECISIONS.read_text()
    entries = ENTRY.findall(text)
    assert len(entries) == len(re.findall(r"^## ", text, re.M)), "an entry heading not of the form '## D-nn YYYY-MM-DD: title'"
    assert [d for d, _ in entries] == [f"D-{n:02d}" for n in range(1, len(entries) + 1)]
    dates = [date for _, date in entries]
    assert dates == sorted(dates), "entries out of date order"


def test_every_cited_decision_exists():
    known = {d for d, _ in ENTRY.findall(DECISIONS.read_text())}
    cited = {(p.relative_to(ROOT).as_posix(), d) for p in [*code_files(), ROOT / "README.md", ROOT / "docs" / "ARCHITECTURE.md"] for d in CITATION.findall(p.read_text())}
    assert sorted((path, d) for path, d in cited if d not in known) == []


def test_code_that_points_at_the_decisions_names_one():
    """"decisions.md" in a comment or docstring is followed by the entry's id ("docs/decisions.md, D-07")."""
    loose = [
        f"{p.relative_to(ROOT)}:{p.read_text()[: m.start()].count(chr(10)) + 1}"
        for p in code_files()
        for m in re.finditer(r"decisions\.md(?!,?[\s#]*D-\d\d)", p.read_text())
    ]
    assert loose == []
