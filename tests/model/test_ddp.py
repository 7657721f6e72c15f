"""`saeda train` under torchrun: 2 processes (gloo, CPU) train what 1 process trains.

Real `torch.distributed.run --standalone --nproc_per_node=2` jobs against one process
of the same seed on a tiny dataset (15 train windows: odd-sized global batches split
unevenly over the ranks, and so do the decode shards), for TargetOnly (its val split decides stopping;
the 2-rank run decodes into a --cache), Distill and SAEDA (class-wise MMD over the
global batch).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
from model_datasets import build_dataset
from typer.testing import CliRunner

from saeda_collect.cli.main import app

pytestmark = pytest.mark.slow  # module fixtures train or start processes: not in the fast lane

SAEDA = Path(sys.executable).with_name("saeda")  # the console script, as `torchrun "$(command -v saeda)"` runs it
# TargetOnly stops on its val split's loss, which every rank must average to stop at the
# same epoch. Distill and SAEDA run a fixed schedule (patience = epochs: no stage stops
# early), so that what is compared is their gradients over the global batch, not a
# stopping decision that round-off can flip where a held-out loss improves by about
# min_delta.
CASES = {
    "target-only": ["--labelled-per-class", "0", "--epochs", "20", "--param", "patience=2"],
    "distill": ["--labelled-per-class", "2", "--epochs", "6", "--param", "patience=6"],
    "saeda": ["--labelled-per-class", "2", "--epochs", "6", "--param", "patience=6"],
}
COMMON = ["--size", "8x8"]
# How far apart float32 alone puts the two set-ups (u = 2**-24 = 6e-8, unit round-off):
# - Two ranks sum a gradient in another order than one process (per block, then an
#   all-reduce). A sum of n terms reordered moves by at most n*u relative (Higham's
#   gamma_n): 2e-6 for the 32 rows of a batch. Adam takes each step from such a gradient,
#   so S steps drift by at most S * n * u where nothing amplifies it: 4e-4 over the 200
#   steps a stage here takes at most. RTOL = 1e-2 leaves 25x for what training amplifies
#   (measured: at most 4e-5 apart, on AVX-512 and AVX2 kernels; the test prints it).
# - A cross-entropy near 0 is logsumexp(z) - z_y, each carrying an absolute error of
#   about u * |z|: 1e-6 for logits of 15, the resolution of such a loss itself (a held-out
#   loss of 1e-4 can only agree to ~1%). ATOL = 1e-5 is 10x that.
RTOL = 1e-2
ATOL = 1e-5


def torchrun(args: list[str], out: Path) -> subprocess.Popen:
    launcher = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2"]
    env = os.environ | {"OMP_NUM_THREADS": "1"}
    return subprocess.Popen(
        [*launcher, str(SAEDA), "train", *args, "--out", str(out)], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )


def stages(run: Path) -> dict[str, dict]:
    history = torch.load(run / "model.pt", weights_only=True)["history"]
    return {name: h for name, h in history.items() if isinstance(h, dict) and "val" in h}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    return build_dataset(tmp_path_factory.mktemp("ddp"))


@pytest.mark.parametrize("method", CASES)
def test_two_ranks_train_what_one_process_trains(dataset: Path, method: str, tmp_path: Path) -> None:
    args = [f"{dataset}@1.0.0", "--method", method, *CASES[method], *COMMON]
    cache = ["--cache", str(tmp_path / "cache")] if method == "target-only" else []
    one, two = tmp_path / "one" / "run", tmp_path / "two" / "run"
    job = torchrun(args + cache, two)  # while it runs, the one-process run here
    single = CliRunner().invoke(app, ["train", *args, "--out", str(one)])
    output = job.communicate(timeout=120)[0]
    assert single.exit_code == 0 and job.returncode == 0, single.output + output

    assert [p.name for p in two.parent.iterdir()] == ["run"]  # one folder, no partial left by another rank
    assert output.count("run folder:") == 1  # rank 0 alone reports
    assert json.loads((two / "config.json").read_text())["world_size"] == 2
    assert json.loads((one / "config.json").read_text())["world_size"] == 1
    h1, h2 = stages(one), stages(two)
    assert h1.keys() == h2.keys() and h1
    for name in h1:
        same = ("epochs", "best_epoch", "stopped", "steps")
        assert {k: h2[name][k] for k in same} == {k: h1[name][k] for k in same}, name
        drift = np.max(np.abs(np.subtract(h2[name]["val"], h1[name]["val"])) / np.abs(h1[name]["val"]))
        print(f"{method} {name}: held-out losses {drift:.1e} apart (relative)")
        np.testing.assert_allclose(h2[name]["val"], h1[name]["val"], rtol=RTOL, atol=ATOL, err_msg=name)
    m1, m2 = (json.loads((r / "metrics.json").read_text()) for r in (one, two))
    assert abs(m2["accuracy"] - m1["accuracy"]) <= 1 / m1["n"]
    p1, p2 = (pd.read_csv(r / "predictions.csv") for r in (one, two))
    assert (p1["prediction"] != p2["prediction"]).sum() <= 1
