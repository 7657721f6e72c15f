"""Run a script in a Python where zarr-python (and its dependencies) import but saeda does not:
what any reader of a session or a pack has."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

PROJECT = Path(__file__).resolve().parents[2]

# Run isolated (-I: no user site, no PYTHONPATH). The project's source tree comes last in argv.
WITHOUT_SAEDA = """
import os, sys
project = os.path.realpath(sys.argv.pop())
# Only the source tree itself: a venv inside it (.venv/, as CI makes) must keep its site-packages.
sys.path = [p for p in sys.path if p and os.path.realpath(p) != project]
# The editable install finds saeda_collect through a meta-path finder: take it out too.
sys.meta_path = [f for f in sys.meta_path if "editable" not in (getattr(f, "__module__", "") + type(f).__module__).lower()]
sys.path_hooks = [h for h in sys.path_hooks if "editable" not in getattr(h, "__module__", "").lower()]
sys.path_importer_cache.clear()
try:
    import saeda_collect
    raise SystemExit("saeda_collect must not be importable here")
except ImportError:
    pass
"""


def run_without_saeda(script: str, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    """`script` (which reads its arguments from sys.argv[1:]) run where saeda cannot be imported."""
    return subprocess.run(
        [sys.executable, "-I", "-c", WITHOUT_SAEDA + script, *args, str(PROJECT)], capture_output=True, text=True, cwd=cwd
    )
