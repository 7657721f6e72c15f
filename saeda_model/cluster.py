"""`saeda sweep --scheduler / --workers`: the sweep's fits on a dask.distributed cluster.

Only the dataset target (a path string) and each cell's RunSpec travel: every worker
process opens the version itself and decodes the splits once, memoised
(`worker_splits`), for all the fits it runs, so nothing big goes through the
scheduler. A fit that raises is run once more (retries=1); one whose worker dies is
run once more elsewhere (allowed-failures 1 on the local cluster), then KilledWorker.
Either way it comes back as a failed row, never dropped.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import dask
from distributed import Client, Future, KilledWorker, LocalCluster, wait
from distributed.comm import CommClosedError, connect

from saeda_collect.addresses import VERSION, resolve
from saeda_collect.dataset.reader import open_version
from saeda_collect.errors import ConfigError, first_line
from saeda_model.sweep import Cell, FitCells, Splits, SweepGrid, decode_sweep, failed_row, fit_cell
from saeda_model.transform import ViewSpec

CONNECT_S = 10
POLL_S = 5.0  # how often a sweep looks at its cluster while it waits for fits
NO_WORKERS_S = 120.0  # a cluster without a worker this long ends the sweep (long enough for a nanny's restart)
# Retry a fit once after its worker dies, then KilledWorker; one task per worker at a
# time (the default 1.1 queues a second one there), so a dying worker takes down only
# the fit it was running.
LOCAL_CONFIG = {"distributed.scheduler.allowed-failures": 1, "distributed.scheduler.worker-saturation": 1.0}
# dask starts workers with MALLOC_TRIM_THRESHOLD_=65536: a torch fit then spent most of
# its time in the kernel handing memory back (sys 24 s against 2 s, 2.2x the wall time).
UNSET_ENVIRON = "MALLOC_TRIM_THRESHOLD_"


def cluster_fits(scheduler: str | None, workers: int | None) -> FitCells:
    """`run_sweep`'s fit_cells on the cluster at `scheduler` or on `workers` local processes."""
    if scheduler is not None and workers is not None:
        raise ConfigError("--scheduler and --workers: give one (an existing dask cluster, or N local worker processes)")

    def fit_cells(grid: SweepGrid, cells: list[Cell], on_row: Callable[[dict[str, Any]], None], cache: Path | None) -> None:
        with sweep_client(scheduler, workers) as client:
            fit_on_cluster(client, grid, cells, on_row, cache=cache)

    return fit_cells


@contextlib.contextmanager
def sweep_client(scheduler: str | None, workers: int | None) -> Iterator[Client]:
    """A client of the cluster at `scheduler`, or of `workers` local processes started
    now (one thread each, no dashboard, on 127.0.0.1) and stopped on exit."""
    if scheduler is not None:
        check_scheduler_answers(scheduler)
        try:
            client = Client(scheduler, timeout=CONNECT_S)
        except (OSError, TimeoutError, ValueError) as e:
            raise ConfigError(f"--scheduler {scheduler}: cannot connect ({first_line(e)})") from e
        with client:
            yield client
        return
    if workers is None or workers < 1:
        raise ConfigError(f"--workers {workers}: give a number of worker processes >= 1")
    environ = {k: v for k, v in dask.config.get("distributed.nanny.pre-spawn-environ").items() if k != UNSET_ENVIRON}
    with dask.config.set(LOCAL_CONFIG | {"distributed.nanny.pre-spawn-environ": environ}):
        # No dashboard; the scheduler's own HTTP server (health, metrics) on a free local port,
        # not dask's default 8787, which another cluster may hold (dask then warns on stderr).
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            host="127.0.0.1",
            scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
        )
    with cluster, Client(cluster) as client:
        yield client


def check_scheduler_answers(scheduler: str) -> None:
    """ConfigError unless `scheduler` answers as a dask scheduler within CONNECT_S: Client's
    own timeout covers the TCP connect, not the handshake after it (a listener that took the
    connection and never spoke held `sweep --scheduler` for 121 s, and Client for 300+ s)."""
    try:
        reply = asyncio.run(asyncio.wait_for(_identity(scheduler), CONNECT_S))
    except TimeoutError as e:
        raise ConfigError(
            f"--scheduler {scheduler}: took the connection but did not answer as a dask scheduler within {CONNECT_S} s; check the address"
        ) from e
    except (OSError, ValueError, CommClosedError) as e:
        raise ConfigError(f"--scheduler {scheduler}: cannot connect ({first_line(e)})") from e
    if not isinstance(reply, dict) or reply.get("type") != "Scheduler":
        raise ConfigError(f"--scheduler {scheduler}: answered, but not as a dask scheduler does ({str(reply)[:80]}); check the address")


async def _identity(address: str) -> Any:
    comm = await connect(address, timeout=CONNECT_S)
    try:
        await comm.write({"op": "identity"})
        return await comm.read()
    finally:
        comm.abort()


def fit_on_cluster(
    client: Client, grid: SweepGrid, cells: list[Cell], on_row: Callable[[dict[str, Any]], None], *, cache: Path | None = None
) -> None:
    """Fit `cells` on the cluster; `on_row(row)` as each finishes (a failed row for one that
    failed). A cluster left without a worker for NO_WORKERS_S ends it with one line."""
    target, folder = worker_target(grid.dataset), None if cache is None else str(Path(cache).resolve())
    futures = {
        client.submit(fit_remote, target, tuple(grid.sensors), grid.view, folder, cell, retries=1, pure=False): cell for cell in cells
    }
    pending, workerless_since = set(futures), None
    while pending:
        try:
            done, pending = wait(pending, timeout=POLL_S, return_when="FIRST_COMPLETED")
        except TimeoutError:
            done = set()
        for future in done:
            row = finished_row(future, futures[future])
            if row is None:  # lost with its worker: fitted again once a worker is there
                pending.add(future)
            else:
                on_row(row)
        workerless_since = without_workers_since(client, workerless_since, len(pending))


def finished_row(future: Future, cell: Cell) -> dict[str, Any] | None:
    """The row of a future `wait` found done; None where its result was lost with the worker
    that held it before it was fetched (the future waits on a worker to fit it again: fetched
    without a bound, it held a sweep on a cluster whose workers had all died)."""
    try:
        return future.result(timeout=POLL_S)
    except TimeoutError:
        return None
    except Exception as e:  # the fit's own error (raised twice), or KilledWorker
        return failed_row(cell, error_line(e))


def without_workers_since(client: Client, since: float | None, unfitted: int) -> float | None:
    """When the cluster was last seen without a worker (None while it has one); ConfigError
    once that lasts NO_WORKERS_S. Fits wait on a worker with no end of their own: a local
    worker killed under load and never restarted held a sweep for over 10 minutes."""
    if not unfitted or client.nthreads():
        return None
    now = time.monotonic()
    if since is not None and now - since > NO_WORKERS_S:
        raise ConfigError(
            f"the cluster has had no worker for {NO_WORKERS_S:g} s; {unfitted} cells are not fitted "
            "(the others are in cells.csv): start workers, then run the sweep again with --resume"
        )
    return now if since is None else since


def fit_remote(target: str, sensors: tuple[str, ...], view: ViewSpec, cache: str | None, cell: Cell) -> dict[str, Any]:
    """On a worker: one cell's row, on the splits this process decoded for the first of its fits."""
    return fit_cell(worker_splits(target, sensors, view, cache), cell)


@functools.lru_cache(maxsize=2)
def worker_splits(target: str, sensors: tuple[str, ...], view: ViewSpec, cache: str | None) -> Splits:
    """The decoded splits, once per worker process and dataset/view/cache (2: the
    sweeps of one long-lived cluster may alternate)."""
    return decode_sweep(open_version(target), list(sensors), view, cache=None if cache is None else Path(cache))


def worker_target(dataset: str) -> str:
    """`dataset` as the workers should open it: a local path made absolute (their working
    folder may differ); URLs as given."""
    if "://" in dataset:
        return dataset
    named = resolve(dataset, error=ConfigError)
    path = str(named.path.resolve())
    return f"{path}@{named.version}" if named.kind == VERSION else path


def error_line(error: BaseException) -> str:
    """One line for cells.csv and the terminal."""
    if isinstance(error, KilledWorker):
        return f"KilledWorker: its worker died on each of {error.allowed_failures + 1} tries"
    return f"{type(error).__name__}: {first_line(error)}" if str(error).strip() else type(error).__name__
