"""The demo's simulated sessions and dataset version (lab side): `saeda demo` and
tools/make_results.py build their data with these.

`console` is anything with a `print(text)` method (a rich Console in the CLI).
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from saeda_collect.errors import DeviceError

if TYPE_CHECKING:
    from saeda_collect.simulation.route import Leg

DEMO_TASK = "floor"
CAPTURE = "from saeda_collect.cli.main import main; main()"


def capture_all(console: Any, folder: Path, seconds: float, sessions_per_class: int = 1, *, fast: bool = False) -> list[Path]:
    """`sessions_per_class` `saeda capture --simulate` processes per class, all at once.

    Each session has its own seed, hence its own scene; with 3 or more per class the
    dataset splits whole sessions, so test windows come from scenes never trained on.
    `fast`: capture at simulated time (`--fast`: the same frames, nominal stamps), one
    process after another, since such a capture is bound by the CPU, not the clock.
    """
    from saeda_collect.session.verify import verify
    from saeda_collect.tasks import get_task

    labels = get_task(DEMO_TASK).labels
    runs = [(label, i + len(labels) * k) for k in range(sessions_per_class) for i, label in enumerate(labels)]
    console.print(f"1/4 capturing {len(runs)} simulated {DEMO_TASK} sessions of {seconds:g} s {'at simulated time' if fast else 'in parallel'} ...")
    procs = []
    for label, seed in runs:
        cmd = [sys.executable, "-c", CAPTURE, "capture", "--simulate", "--task", DEMO_TASK, "--label", label,
               "--duration", str(seconds), "--out", str(folder), "--seed", str(seed), "--quiet"] + (["--fast"] if fast else [])  # fmt: skip
        procs.append((label, subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)))
        if fast:
            procs[-1][1].wait()
    paths = []
    for label, proc in procs:
        stdout, stderr = proc.communicate()
        if proc.returncode != 0:
            raise DeviceError(f"simulated capture of {label!r} failed: {stderr.strip().splitlines()[-1] if stderr.strip() else proc.returncode}")
        path = Path(stdout.strip().splitlines()[-1])
        problems = verify(path)
        console.print(f"    {label:<17} {path.name}  verify: {'ok' if not problems else problems}")
        paths.append(path)
    return paths


def build_version(console: Any, path: Path, sessions: list[Path]) -> str:
    from saeda_collect.dataset import add_sessions, init_dataset, open_version, tag_version

    console.print(f"2/4 dataset {path}: init, add {len(sessions)} sessions, tag 1.0.0 ...")
    init_dataset(path, DEMO_TASK)
    add_sessions(path, sessions)
    tag_version(path, "1.0.0", "saeda demo: simulated floor sessions")
    target = f"{path}@1.0.0"
    counts = open_version(target).window_table()["split"].value_counts().to_dict()
    console.print("    windows per split: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    return target


def route_sessions(folder: Path, task: str, routes: Sequence[Sequence[Leg]], seeds: Sequence[int]) -> list[Path]:
    """One simulated capture at simulated time per route (scene seed from `seeds`): sessions
    with surface changes for an annotator, their routes kept as the simulator's truth."""
    from saeda_collect.capture.run import simulated_capture_rig
    from saeda_collect.capture.simulated import record_simulated
    from saeda_collect.simulation.route import route_seconds

    paths = []
    for legs, seed in zip(routes, seeds, strict=True):
        rig = simulated_capture_rig(task, None, seed=seed, route=legs)
        paths.append(record_simulated(rig, folder, task=task, label=None, duration_s=route_seconds(legs)).path)
    return paths
