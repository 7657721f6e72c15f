"""saeda sweep on a dask cluster (real LocalClusters of worker processes): the same
table as in-process, one decode per worker, failed fits retried once then reported,
and --resume fitting only the missing cells."""

from __future__ import annotations

import ast
import shutil
import time
from pathlib import Path

import dask
import pandas as pd
import pytest
import sweep_worker_hooks
from distributed import Client, LocalCluster
from model_datasets import build_dataset
from typer.testing import CliRunner

from saeda_collect.cli.main import app
from saeda_model import sweep

pytestmark = pytest.mark.slow  # module fixtures train or start processes: not in the fast lane

runner = CliRunner()
HOOKS = str(Path(sweep_worker_hooks.__file__).resolve())
# 4 budget cells, 2 x 2 "alone" and 2 fusion cells: 10 fits, more than 2 x the workers'
# threads (dask queues such a group on the scheduler, handing each worker one at a time)
GRID = [
    "--methods",
    "target-only,coral",
    "--budgets",
    "1",
    "--seeds",
    "2",
    "--directions",
    "lidar->radar",
    "--epochs",
    "2",
    "--size",
    "4x4",
]
SCORES = ["direction", "method", "budget", "seed", "score", "macro_f1"]


def sweep_args(dataset: str, out: Path, *extra: str) -> list[str]:
    return ["sweep", dataset, *GRID, "--out", str(out), *extra]


@pytest.fixture(scope="module")
def in_process(tmp_path_factory):
    """(dataset target, the in-process sweep's folder)."""
    root = tmp_path_factory.mktemp("cluster")
    dataset = f"{build_dataset(root, sessions_per_class=3, seconds=20.0)}@1.0.0"  # 20 s sessions: several test windows per class
    result = runner.invoke(app, sweep_args(dataset, root / "in-process"))
    assert result.exit_code == 0, result.output
    return dataset, root / "in-process"


def assert_same_tables(a: Path, b: Path) -> None:
    pd.testing.assert_frame_equal(pd.read_csv(a / "cells.csv")[SCORES], pd.read_csv(b / "cells.csv")[SCORES], check_exact=True)
    for name in ("table.csv", "columns.csv"):
        pd.testing.assert_frame_equal(pd.read_csv(a / name), pd.read_csv(b / name), check_exact=True)


def test_local_workers_give_the_in_process_table(in_process, tmp_path):
    dataset, reference = in_process
    result = runner.invoke(app, sweep_args(dataset, tmp_path / "w2", "--workers", "2"))
    assert result.exit_code == 0, result.output
    assert_same_tables(reference, tmp_path / "w2")
    assert list(pd.read_csv(tmp_path / "w2" / "cells.csv").columns) == list(
        pd.read_csv(reference / "cells.csv").columns
    )  # no status column


def test_each_worker_decodes_the_splits_once(in_process, tmp_path):
    dataset, reference = in_process
    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, host="127.0.0.1", preload=[HOOKS]
        ) as cluster,
        Client(cluster) as client,
    ):
        result = runner.invoke(app, sweep_args(dataset, tmp_path / "s", "--scheduler", cluster.scheduler_address))
        assert result.exit_code == 0, result.output
        counts = list(client.run(sweep_worker_hooks.counts).values())  # counted in each worker process
    assert_same_tables(reference, tmp_path / "s")
    assert sum(c.get("fits", 0) for c in counts) == 10 and max(c.get("fits", 0) for c in counts) > 1
    assert all(c["decodes"] == 3 for c in counts if c.get("fits")), counts  # train, val, test: once per worker, not per fit


def test_failed_fits_are_retried_once_then_reported(in_process, tmp_path, monkeypatch):
    dataset, reference = in_process
    monkeypatch.setenv("SWEEP_TEST_FAULTS", str(tmp_path))  # inherited by the worker processes
    out = tmp_path / "faulty"
    # One task at a time on each 1-thread worker: the worker a hook kills holds no second,
    # queued fit that its death would count against (under load a queued target-only fit
    # died with it twice and was reported as killed).
    with dask.config.set({"distributed.worker.preload": [HOOKS], "distributed.scheduler.worker-saturation": 1.0}):
        result = runner.invoke(app, sweep_args(dataset, out, "--workers", "2"))
    assert result.exit_code == 1, result.output
    assert "failed: lidar -> radar coral k=1 seed 0: KilledWorker: its worker died on each of 2 tries" in result.output
    assert "failed: lidar -> radar coral k=1 seed 1: RuntimeError: injected failure\n" in result.output
    attempts = [ast.literal_eval(line) for line in (tmp_path / "attempts.txt").read_text().splitlines()]
    assert sorted(attempts) == sorted([sweep_worker_hooks.KILLED] * 2 + [sweep_worker_hooks.RAISES] * 2)  # each tried twice
    cells, full = pd.read_csv(out / "cells.csv", keep_default_na=False), pd.read_csv(reference / "cells.csv")
    failed = cells[cells.status == "failed"]
    assert len(cells) == 10 and failed[["method", "seed"]].values.tolist() == [["coral", 0], ["coral", 1]]
    assert set(failed.error) == {"KilledWorker: its worker died on each of 2 tries", "RuntimeError: injected failure"}
    ok = cells.status == "ok"
    assert cells[ok]["score"].astype(float).tolist() == full[ok.to_numpy()]["score"].tolist()  # the others fitted as in-process
    table = pd.read_csv(out / "table.csv")
    coral = table[table.method == "coral"].iloc[0]
    assert coral["failed"] == 2 and coral["count"] == 0 and table[table.method != "coral"]["failed"].eq(0).all()
    assert "(2 failed)" in pd.read_csv(out / "columns.csv", keep_default_na=False).set_index("method").loc["coral", "lidar -> radar"]


def test_resume_fits_only_the_missing_cells(in_process, tmp_path, monkeypatch):
    dataset, reference = in_process
    out = tmp_path / "resumed"
    shutil.copytree(reference, out)
    cells = pd.read_csv(out / "cells.csv")
    missing = cells.iloc[[1, 4, 9]]
    cells.drop(index=missing.index).to_csv(out / "cells.csv", index=False)
    fitted, on_disk = [], []
    fit_cell = sweep.fit_cell

    def recorded(splits, cell):
        fitted.append(cell.key)
        on_disk.append(len(pd.read_csv(out / "cells.csv")))
        return fit_cell(splits, cell)

    monkeypatch.setattr(sweep, "fit_cell", recorded)
    result = runner.invoke(app, sweep_args(dataset, out, "--resume"))
    assert result.exit_code == 0, result.output
    assert fitted == [tuple(r) for r in missing[["direction", "method", "budget", "seed"]].values.tolist()]
    assert on_disk == [7, 8, 9]  # cells.csv rewritten as each fit finished
    assert_same_tables(reference, out)
    again = runner.invoke(app, sweep_args(dataset, out, "--resume", "--seeds", "3"))
    assert again.exit_code == 2 and "grid" in again.output and "differs" in again.output
    used = runner.invoke(app, sweep_args(dataset, out))
    assert used.exit_code == 2 and "--resume" in used.output


def test_scheduler_and_workers_together_is_refused(tmp_path):
    result = runner.invoke(
        app, ["sweep", "unused@1.0.0", "--scheduler", "tcp://127.0.0.1:1", "--workers", "2", "--out", str(tmp_path / "s")]
    )
    assert result.exit_code == 2 and "--scheduler and --workers" in result.output and len(result.output.strip().splitlines()) == 1


def test_a_cluster_without_workers_ends_the_sweep_in_one_line(in_process, tmp_path, monkeypatch):
    """Fits wait on a worker with no end of their own: a sweep whose local workers were
    killed under load and never restarted waited over 10 minutes."""
    from saeda_model import cluster

    dataset, _ = in_process
    monkeypatch.setattr(cluster, "NO_WORKERS_S", 1.0)  # 120 s in use: the rule is tested, not its length
    monkeypatch.setattr(cluster, "POLL_S", 0.2)
    with LocalCluster(n_workers=0, processes=True, dashboard_address=None, host="127.0.0.1") as empty:
        result = runner.invoke(app, sweep_args(dataset, tmp_path / "s", "--scheduler", empty.scheduler_address))
    assert result.exit_code == 2, result.output
    (line,) = [line for line in result.output.splitlines() if line.startswith("error:")]
    assert "no worker for 1 s; 10 cells are not fitted" in line and "--resume" in line, result.output


def _one() -> int:
    return 1


def test_a_result_lost_with_its_worker_is_waited_for_again_not_fetched_for_ever(monkeypatch):
    """`wait` reports a fit done; its worker dies before the result is fetched: the future is
    lost (it waits on a worker to run again), and a fetch without a bound held a sweep on a
    cluster whose workers had all died beyond the no-worker rule. The fetch gives it back."""
    from saeda_model import cluster

    monkeypatch.setattr(cluster, "POLL_S", 0.5)
    with LocalCluster(n_workers=1, processes=False, dashboard_address=None) as local, Client(local) as client:
        done, lost = client.submit(_one, pure=False), client.submit(_one, pure=False)
        client.gather([done, lost])
        assert cluster.finished_row(done, None) == 1
        local.scale(0)
        while client.nthreads():
            time.sleep(0.05)
        assert lost.status == "lost"
        assert cluster.finished_row(lost, None) is None
