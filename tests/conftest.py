"""Fixtures shared by the dataset tests (where their datasets live: a folder or S3), and
the lab lane.

tests/collect tests the lab side, tests/model the trainer; the tests here are the
project's own (docs, layers, stored formats), and tests/helpers holds what tests share.
The lab lane (`SAEDA_TEST_LANE=lab python -m pytest -m "not train"`, in a venv without
the train extra, .ci/run) proves that capture and curation work without the trainer's
packages: it leaves out tests/model, and the tests marked `train` (a test of the lab side
that also runs a trainer imports it inside the test).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator

import pytest
from s3_server import S3Server, s3_server


@pytest.fixture(scope="session")
def s3() -> Iterator[S3Server]:
    """One moto S3 server for the whole run (a bucket per test keeps tests apart)."""
    with s3_server() as (_, server):
        yield server


@pytest.fixture
def s3_env(s3: S3Server, monkeypatch: pytest.MonkeyPatch) -> S3Server:
    """The AWS variables pointing at the test server, for this test (and its subprocesses)."""
    for key, value in s3.env().items():
        monkeypatch.setenv(key, value)
    return s3


@pytest.fixture(params=["folder", "s3"])
def dataset_at(request: pytest.FixtureRequest, tmp_path) -> Callable[[str], str]:
    """name -> where a dataset of that name lives: a folder under tmp_path, or a prefix in a new S3 bucket."""
    if request.param == "folder":
        return lambda name: str(tmp_path / name)
    bucket = request.getfixturevalue("s3_env").new_bucket()
    return lambda name: f"s3://{bucket}/{name}"


# The lab lane runs tests/collect and the project-wide tests here; tests/model is the trainer's.
collect_ignore = ["model"] if os.environ.get("SAEDA_TEST_LANE") == "lab" else []


def pytest_configure(config: pytest.Config) -> None:
    """SAEDA_TEST_TORCH_THREADS=N runs the suite's own torch work on N intra-op threads
    (fits pick their own, MethodSettings.n_threads): the suite must pass at 1 and at 2."""
    threads = os.environ.get("SAEDA_TEST_TORCH_THREADS")
    if threads:
        import torch

        torch.set_num_threads(int(threads))
