"""A sweep's fits in this process against 2 local dask worker processes, and the scheduler's cost per fit.

    python tools/bench_sweep.py DS@1.0.0 [--methods target-only] [--budgets 1,2,3,4,5] [--seeds 2] [--epochs N]

The grid (default: TargetOnly, 5 budgets x 2 seeds x both directions, no five
columns: 20 fits of a few seconds) runs three times, side by side: (a) `saeda sweep`
in-process, (b) `saeda sweep --workers 2` (cluster start, one decode per worker and
stop included), then prints the wall times, their ratio and whether both wrote the
same table; (c) on a fresh 2-worker cluster whose workers have decoded the splits,
each fit alone, one after another: the time the client waits for it minus the fit's
own time measured in the worker, summed over fits and divided by them, is the
scheduler's overhead per fit, printed as a share of the mean fit time. Every fit
uses one torch thread (the methods' default), in-process too.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import pandas as pd

from saeda_model.cluster import cluster_fits, fit_on_cluster, sweep_client, worker_splits, worker_target
from saeda_model.sweep import SweepGrid, grid_cells, run_sweep


def timed_sweep(grid: SweepGrid, out: Path, workers: int | None = None) -> tuple[float, pd.DataFrame]:
    began = time.perf_counter()
    result = run_sweep(grid, out, fit_cells=None if workers is None else cluster_fits(None, workers))
    return time.perf_counter() - began, result.table


def warm(target: str, sensors: tuple[str, ...], view: Any) -> None:
    """On a worker: decode the splits into its memo (returns nothing: no arrays come back)."""
    worker_splits(target, sensors, view, None)


def overhead(grid: SweepGrid) -> tuple[float, float, int]:
    """(mean client-side seconds minus in-worker fit seconds, mean fit seconds, fits), one fit at a time."""
    waits, fits = [], []
    with sweep_client(None, 2) as client:
        client.run(warm, worker_target(grid.dataset), tuple(grid.sensors), grid.view)
        for cell in grid_cells(grid):
            rows: list[dict[str, Any]] = []
            began = time.perf_counter()
            fit_on_cluster(client, grid, [cell], rows.append)
            waits.append(time.perf_counter() - began)
            fits.append(rows[0]["seconds"])
    n = len(fits)
    return (sum(waits) - sum(fits)) / n, sum(fits) / n, n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset", help="dataset version PATH@VER")
    ap.add_argument("--methods", default="target-only")
    ap.add_argument("--budgets", default="1,2,3,4,5")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--directions", default="lidar->radar,radar->lidar")
    ap.add_argument("--epochs", type=int, default=None)
    args = ap.parse_args()
    grid = SweepGrid.parse(args.dataset, args.methods, args.budgets, args.seeds, args.directions, columns=False, epochs=args.epochs)
    n = len(grid_cells(grid))
    print(
        f"{args.dataset}: {n} fits ({args.methods}, budgets {args.budgets}, {args.seeds} seeds, {args.directions}); load average {os.getloadavg()[0]:.1f}, {os.cpu_count()} cores"
    )
    with tempfile.TemporaryDirectory() as tmp:
        alone, table = timed_sweep(grid, Path(tmp) / "in-process")
        print(f"in-process       {alone:7.1f} s   (load average {os.getloadavg()[0]:.1f})", flush=True)
        local, table2 = timed_sweep(grid, Path(tmp) / "workers", workers=2)
        same = table.equals(table2)
        print(
            f"--workers 2      {local:7.1f} s   {alone / local:.2f}x faster (target >= 1.7x); same table: {'yes' if same else 'NO'} (load average {os.getloadavg()[0]:.1f})",
            flush=True,
        )
    extra, fit, count = overhead(grid)
    print(
        f"scheduler        {extra * 1000:7.1f} ms per fit over {count} fits, one at a time on warm workers: {100 * extra / fit:.2f}% of the mean fit ({fit:.2f} s; target < 2%)"
    )
    print(f"(load average {os.getloadavg()[0]:.1f}: other jobs share these cores, so a ratio below 2x measures them too)")


if __name__ == "__main__":
    main()
