"""The demo's simulated sessions and dataset version (lab side): `saeda demo` and
tools/make_results.py build their data with these.

`console` is anything with a `print(text)` method (a rich Console in the CLI).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from saeda_collect.simulation.route import Leg

DEMO_TASK = "floor"
SEEDS_PER_DEMO = 10_000  # scene seeds of demo seed s: s * SEEDS_PER_DEMO + index, so each demo seed is a new world


@dataclass(frozen=True)
class DemoSessions:
    """The captured session folders: labelled ones, and unlabelled ones (the rig's pairs)
    with the surface the simulator rendered, which an annotator would find by looking."""

    labelled: list[Path]
    unlabelled: dict[Path, str]


def capture_sessions(console: Any, folder: Path, seconds: float, labelled: int, unlabelled: int = 0, seed: int = 0) -> DemoSessions:
    """`labelled` labelled and `unlabelled` unlabelled simulated sessions per class, each
    its own scene, captured at simulated time (`saeda capture --simulate --fast`: the
    frames a real-time capture records, rendered as fast as the simulator can).

    With 3 or more labelled sessions per class the dataset splits whole sessions, so test
    windows come from scenes never trained on; unlabelled sessions are train-split pairs.
    """
    from saeda_collect.capture.run import simulated_capture_rig
    from saeda_collect.capture.simulated import record_simulated
    from saeda_collect.tasks import get_task

    labels = get_task(DEMO_TASK).labels
    plan = [
        (label, k < labelled, seed * SEEDS_PER_DEMO + i + len(labels) * k)
        for k in range(labelled + unlabelled)
        for i, label in enumerate(labels)
    ]
    console.print(
        f"1/5 capturing {len(plan)} simulated {DEMO_TASK} sessions of {seconds:g} s, {labelled} labelled and {unlabelled} unlabelled per class, "
        "at simulated time (saeda capture --simulate --fast: rendered as fast as the simulator can, not paced in real time) ..."
    )
    captured = DemoSessions([], {})
    for label, is_labelled, scene in plan:
        rig = simulated_capture_rig(DEMO_TASK, label, seed=scene)
        path = record_simulated(rig, folder, task=DEMO_TASK, label=label if is_labelled else None, duration_s=seconds).path
        if is_labelled:
            captured.labelled.append(path)
        else:
            captured.unlabelled[path] = label
    return captured


def build_version(console: Any, path: Path, sessions: list[Path]) -> str:
    """init, add `sessions`, tag 1.0.0; prints the windows per split and how they were split."""
    from saeda_collect.dataset import add_sessions, init_dataset, tag_version

    console.print(f"2/5 dataset {path}: init, add {len(sessions)} sessions (each verified), tag 1.0.0 ...")
    init_dataset(path, DEMO_TASK)
    add_sessions(path, sessions)
    tag_version(path, "1.0.0", "saeda demo: simulated floor sessions")
    target = f"{path}@1.0.0"
    print_splits(console, target)
    return target


def print_splits(console: Any, target: str) -> None:
    from saeda_collect.dataset import open_version

    table = open_version(target).window_table(include_unlabelled=True)
    per_split = table.groupby("split").agg(
        windows=("window", "size"), sessions=("session_id", "nunique"), unlabelled=("labelled", lambda s: int((~s).sum()))
    )
    parts = [
        f"{name} {r.windows} windows of {r.sessions} sessions" + (f" ({r.unlabelled} unlabelled)" if r.unlabelled else "")
        for name, r in per_split.iterrows()
    ]
    console.print("    " + "; ".join(parts))


def label_afterwards(path: Path, surfaces: dict[Path, str], version: str) -> str:
    """Label every window of the unlabelled sessions with its surface and tag `version`:
    what an annotator does later (here the simulator's surface stands in for the
    annotator's eye). Their windows stay in the train split (labels never move a session)."""
    from saeda_collect.dataset import tag_version
    from saeda_collect.dataset.labels import open_label_target
    from saeda_collect.labels.state import LabelRequest, set_labels
    from saeda_collect.session.reader import Session

    requests = [LabelRequest(label, Session(p).session_id, start_s=0.0, end_s=float("inf")) for p, label in surfaces.items()]
    set_labels(
        open_label_target(str(path)), requests, "saeda demo", "the unlabelled sessions labelled afterwards, for the every-label ceiling"
    )
    tag_version(path, version, "saeda demo: every session labelled")
    return f"{path}@{version}"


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
