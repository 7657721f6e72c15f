"""The import layers (.importlinter): no module imports from a layer above its own, and every
module of saeda_collect and saeda_model has a layer and a line in docs/ARCHITECTURE.md."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_import_linter_contracts_are_kept():
    lint = Path(sys.executable).with_name("lint-imports")
    result = subprocess.run([str(lint), "--config", str(ROOT / ".importlinter")], capture_output=True, text=True, cwd=ROOT)
    assert result.returncode == 0, result.stdout[-3000:]
    assert "0 broken" in result.stdout


def module_names() -> set[str]:
    """Every module of both packages by its dotted name (a package by its folder's)."""
    files = [p.relative_to(ROOT).with_suffix("") for pkg in ("saeda_collect", "saeda_model") for p in (ROOT / pkg).rglob("*.py")]
    return {".".join(f.parts[:-1] if f.name == "__init__" else f.parts) for f in files}


def test_every_module_has_one_line_in_the_architecture():
    lines = re.findall(r"^\| `(saeda_(?:collect|model)[\w.]*)` \|", (ROOT / "docs" / "ARCHITECTURE.md").read_text(), flags=re.MULTILINE)
    modules = module_names()
    assert sorted(modules - set(lines)) == [], "modules without a line in docs/ARCHITECTURE.md"
    assert sorted(set(lines) - modules) == [], "lines in docs/ARCHITECTURE.md naming no module"
    assert len(lines) == len(set(lines)), "a module with two lines in docs/ARCHITECTURE.md"


TRAINER_PACKAGES = {"saeda_model", "torch", "sklearn", "matplotlib", "dask", "distributed"}
HELPERS = ROOT / "tests" / "helpers"


def imported_at_load(path: Path) -> set[str]:
    """Top-level package names a test module imports when it loads, and those of the
    tests/helpers modules it imports (an import inside a test is that test's)."""
    body = ast.parse(path.read_text()).body
    names = {alias.name for node in body if isinstance(node, ast.Import) for alias in node.names}
    names |= {node.module for node in body if isinstance(node, ast.ImportFrom) and node.module and not node.level}
    helpers = {HELPERS / f"{n}.py" for n in names} - {path}
    return {n.split(".")[0] for n in names} | set().union(*(imported_at_load(h) for h in helpers if h.is_file()))


def test_the_lab_lanes_tests_load_without_the_trainer():
    """The lab lane picks tests/collect and the project's tests by folder (conftest.py): none
    may import a trainer package when it loads (a lab install has none; a test that trains
    imports it inside the test and is marked train)."""
    lab = [*(ROOT / "tests").glob("test_*.py"), *(ROOT / "tests" / "collect").rglob("test_*.py")]
    assert {
        p.relative_to(ROOT).as_posix(): sorted(imported_at_load(p) & TRAINER_PACKAGES)
        for p in lab
        if imported_at_load(p) & TRAINER_PACKAGES
    } == {}
    assert len(lab) > 40  # the folders are where this test looks


MISSING_TORCH = "import sys; sys.modules['torch'] = None; from saeda_collect.cli.main import main; main()"  # as on a lab install


def test_every_command_is_listed_without_the_trainer_and_a_trainer_command_names_its_extra(tmp_path):
    listed = subprocess.run([sys.executable, "-c", MISSING_TORCH, "--help"], capture_output=True, text=True)
    assert listed.returncode == 0 and all(f" {c} " in listed.stdout for c in ("capture", "dataset", "train", "sweep", "demo"))
    ran = subprocess.run(
        [sys.executable, "-c", MISSING_TORCH, "train", "ds@1.0.0", "--out", str(tmp_path / "run")], capture_output=True, text=True
    )
    assert ran.returncode == 2 and ran.stderr.strip().splitlines() == [
        "error: saeda train needs the trainer's packages (torch is not installed): pip install 'saeda[train]'"
    ]
