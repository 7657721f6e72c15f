"""The documents that code relies on: numbered decisions (docs/decisions.md) and the
README's measured figures, rewritten by tools/make_results.py."""

from __future__ import annotations

import importlib.util
import json
import re
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[1]
DECISIONS = ROOT / "docs" / "decisions.md"
ENTRY = re.compile(r"^## (D-\d\d) (\d{4}-\d\d-\d\d): \S", re.MULTILINE)
CITATION = re.compile(r"\bD-\d\d\b")


def code_files() -> list[Path]:
    """Every Python file that may cite a decision (this checker's own examples aside)."""
    files = [p for folder in ("saeda_collect", "saeda_model", "tests", "tools") for p in (ROOT / folder).rglob("*.py")]
    return [p for p in files if p != Path(__file__).resolve()]


def test_decisions_are_numbered_in_date_order_without_gaps():
    text = DECISIONS.read_text()
    entries = ENTRY.findall(text)
    assert len(entries) == len(re.findall(r"^## ", text, re.MULTILINE)), "an entry heading not of the form '## D-nn YYYY-MM-DD: title'"
    assert [d for d, _ in entries] == [f"D-{n:02d}" for n in range(1, len(entries) + 1)]
    dates = [date for _, date in entries]
    assert dates == sorted(dates), "entries out of date order"


def test_every_cited_decision_exists():
    known = {d for d, _ in ENTRY.findall(DECISIONS.read_text())}
    cited = {
        (p.relative_to(ROOT).as_posix(), d)
        for p in [*code_files(), ROOT / "README.md", ROOT / "docs" / "ARCHITECTURE.md"]
        for d in CITATION.findall(p.read_text())
    }
    assert sorted((path, d) for path, d in cited if d not in known) == []


def test_code_that_points_at_the_decisions_names_one():
    """ "decisions.md" in a comment or docstring is followed by the entry's id ("docs/decisions.md, D-07")."""
    loose = [
        f"{p.relative_to(ROOT)}:{p.read_text()[: m.start()].count(chr(10)) + 1}"
        for p in code_files()
        for m in re.finditer(r"decisions\.md(?!,?[\s#]*D-\d\d)", p.read_text())
    ]
    assert loose == []


def load_make_results():
    spec = importlib.util.spec_from_file_location("make_results", ROOT / "tools" / "make_results.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


FAKE_RESULTS = {
    "command": "python tools/make_results.py --seeds 2",
    "dataset": "results/floor-ds@1.0.0",
    "seeds": 2,
    "budget": 5,
    "size": "32x32",
    "metric": "accuracy",
    "total_min": 3.25,
    "sweep_min": 2.5,
    "tables": {
        "accuracy": {"columns": ["method", "lidar -> radar", "radar -> lidar"], "rows": [["Distill", "0.700 ± 0.010", "0.900 ± 0.020"]]},
        "timings": {"columns": ["method", "direction", "mean fit s", "max fit s"], "rows": [["Distill", "lidar -> radar", 80.5, 99.0]]},
    },
}
README = """# notes
before
<!-- results:accuracy -->
| method | lidar -> radar |
|---|---|
| Distill | 0.1 (retyped) |
<!-- /results -->
between
<!-- results:sandpaper -->
kept: no such table in these results
<!-- /results -->
after
"""


def test_readme_blocks_are_rewritten_from_the_results_and_nothing_else():
    text, names = load_make_results().rewrite_readme(README, FAKE_RESULTS)
    assert names == ["accuracy"]
    assert text == README.replace(
        "| method | lidar -> radar |\n|---|---|\n| Distill | 0.1 (retyped) |\n",
        "| method | lidar -> radar | radar -> lidar |\n|---|---|---|\n| Distill | 0.700 ± 0.010 | 0.900 ± 0.020 |\n\n"
        "`python tools/make_results.py --seeds 2`: dataset results/floor-ds@1.0.0, 2 seeds, view meanstd 32x32, "
        "3.2 min on 2 CPU cores (SIMULATED floor data).\n",
    )
    assert load_make_results().rewrite_readme(text, FAKE_RESULTS)[0] == text  # a second run changes nothing


def test_a_readme_marking_none_of_the_results_tables_is_refused():
    with pytest.raises(SystemExit, match=r"the README marks none of the results' tables \(accuracy, timings\)"):
        load_make_results().rewrite_readme("# notes\n<!-- results:sandpaper -->\nx\n<!-- /results -->\n", FAKE_RESULTS)


def test_the_readme_marks_only_tables_make_results_writes():
    text = (ROOT / "README.md").read_text()
    names = re.findall(r"^<!-- results:([\w-]+) -->$", text, re.MULTILINE)
    assert names and set(names) <= set(load_make_results().HEADINGS)
    assert len(re.findall(r"^<!-- /results -->$", text, re.MULTILINE)) == len(names)


def test_readme_flag_rewrites_the_file_from_out_results_json(tmp_path):
    (tmp_path / "results.json").write_text(json.dumps(FAKE_RESULTS))
    (tmp_path / "README.md").write_text(README)
    args = ["--out", str(tmp_path), "--readme", str(tmp_path / "README.md")]
    done = subprocess.run([sys.executable, str(ROOT / "tools" / "make_results.py"), *args], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == f"{tmp_path / 'README.md'}: rewrote accuracy from {tmp_path / 'results.json'}"
    assert "| Distill | 0.700 ± 0.010 | 0.900 ± 0.020 |" in (tmp_path / "README.md").read_text()
    missing = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "make_results.py"), "--out", str(tmp_path / "none"), "--readme"],
        capture_output=True,
        text=True,
    )
    assert missing.returncode == 1 and missing.stderr.strip().splitlines() == [
        f"error: {tmp_path / 'none' / 'results.json'}: no results to write into the README; run tools/make_results.py --out {tmp_path / 'none'} first"
    ]


def test_a_sweeps_table_becomes_a_results_table_that_json_keeps():
    tool = load_make_results()
    table = pd.DataFrame(
        {
            "direction": ["lidar -> radar", "radar -> lidar", "lidar alone"],
            "method": ["distill", "distill", "target-only"],
            "budget": [5, 5, 0],
            "mean": [0.7, 0.9, 0.95],
            "std": [0.01, 0.02, 0.0],
        }
    )
    doc = json.loads(json.dumps(tool.table_doc(tool.budget_table(table, 5))))
    assert doc == {"columns": ["method", "lidar -> radar", "radar -> lidar"], "rows": [["distill", "0.700 ± 0.010", "0.900 ± 0.020"]]}
    assert tool.markdown(doc).splitlines()[2] == "| distill | 0.700 ± 0.010 | 0.900 ± 0.020 |"
