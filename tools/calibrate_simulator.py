"""Check the simulated rig against the paper's story (simulated data, not real figures).

For each task and sensor: render several sessions per class (one rig, each session
its own scene seed), cut 5 s windows with a 3 s stride, turn each window into
per-pixel temporal mean/std images (downsampled; lidar invalid codes masked, their
fraction a feature), and score a PCA + linear model (LDA for floor types, ridge
for sandpaper roughness) on a session-level split. Also times the renderers.

Targets (design.md): floor lidar ~0.95, floor radar 0.6-0.75, sandpaper R^2 radar > lidar.
Tune saeda_collect/simulation/surfaces.py until they land.

    python tools/calibrate_simulator.py [--sessions 6] [--duration 40] [--seed 0]
"""

from __future__ import annotations

import argparse
import time

from rich.console import Console
from rich.progress import Progress
from rich.table import Table

from saeda_collect.simulation import features as F
from saeda_collect.simulation import make_renderer
from saeda_collect.tasks import get_task

TARGETS = {
    ("floor", "lidar"): "~0.95",
    ("floor", "radar"): "0.6-0.75",
    ("sandpaper", "lidar"): "< radar (paper 0.90)",
    ("sandpaper", "radar"): "> lidar (paper 0.98)",
}


def frames_per_second(modality: str, n: int = 1000) -> float:
    """Rendering rate of one sensor on a wet floor (the most work per frame)."""
    renderer = make_renderer(modality, "wet_leather", "floor", F.SHAPE[modality], 0, 0)
    start = time.perf_counter()
    for k in range(n):
        renderer.frame(k / F.FPS[modality])
    return n / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sessions", type=int, default=6, help="sessions per class")
    parser.add_argument("--duration", type=float, default=40.0, help="seconds per session")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--folds", type=int, default=3, help="session-level folds")
    args = parser.parse_args()
    plan = F.SessionPlan(sessions_per_class=args.sessions, duration_s=args.duration, seed=args.seed)
    console = Console()
    table = Table(
        title=f"Simulated rig (simulated data): {args.sessions} sessions/class x {args.duration:.0f} s, session-level {args.folds}-fold"
    )
    for column in ("task", "sensor", "windows", "metric", "score", "target"):
        table.add_column(column)
    jobs = [(task, modality) for task in ("floor", "sandpaper") for modality in ("lidar", "radar")]
    sessions = sum(len(get_task(t).labels) * args.sessions for t, _ in jobs)
    with Progress(console=console, transient=True) as progress:
        bar = progress.add_task("rendering sessions", total=sessions)
        for task, modality in jobs:
            x, y, groups = F.dataset(modality, task, plan, progress=lambda: progress.advance(bar))
            score = F.session_split_score(task, x, y, groups, folds=args.folds)
            metric = "R^2" if get_task(task).kind == "regression" else "accuracy"
            table.add_row(task, modality, str(len(x)), metric, f"{score:.3f}", TARGETS[task, modality])
    console.print(table)
    speed = Table(title="Rendering speed (one core)")
    for column in ("sensor", "frames/s", "ms/frame", "x real time"):
        speed.add_column(column)
    for modality in ("lidar", "radar"):
        fps = frames_per_second(modality)
        speed.add_row(modality, f"{fps:,.0f}", f"{1e3 / fps:.3f}", f"{fps / F.FPS[modality]:,.0f}")
    console.print(speed)


if __name__ == "__main__":
    main()
