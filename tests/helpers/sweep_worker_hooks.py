"""A dask worker preload for the cluster sweep tests (distributed.worker.preload = [this file]).

In each worker process it counts the splits decoded (WindowDataset.decode) and the
fits run, and, where the environment (inherited from the test) names a folder in
SWEEP_TEST_FAULTS, makes two cells fail: KILLED ends the worker process (os._exit),
RAISES raises; each attempt at either is appended to that folder's attempts.txt.
"""

from __future__ import annotations

import os
from collections import Counter
from pathlib import Path
from typing import Any

KILLED = ("lidar -> radar", "coral", 1, 0)
RAISES = ("lidar -> radar", "coral", 1, 1)
COUNTS: Counter[str] = Counter()


def counts() -> dict[str, int]:
    """This worker's counts (call with client.run)."""
    return dict(COUNTS)


def dask_setup(worker: Any) -> None:
    from saeda_model import cluster
    from saeda_model.data import WindowDataset

    decode, fit_cell = WindowDataset.decode, cluster.fit_cell

    def counted_decode(self: WindowDataset, *args: Any, **kwargs: Any) -> None:
        COUNTS["decodes"] += 1
        decode(self, *args, **kwargs)

    def faulty_fit_cell(splits: Any, cell: Any) -> dict[str, Any]:
        COUNTS["fits"] += 1
        faults = os.environ.get("SWEEP_TEST_FAULTS")
        if faults and cell.key in (KILLED, RAISES):
            with open(Path(faults) / "attempts.txt", "a") as f:
                f.write(f"{cell.key}\n")
            if cell.key == KILLED:
                os._exit(3)
            raise RuntimeError("injected failure\nsecond line")
        return fit_cell(splits, cell)

    WindowDataset.decode = counted_decode
    cluster.fit_cell = faulty_fit_cell
