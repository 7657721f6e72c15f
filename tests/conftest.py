"""Fixtures shared by the dataset tests (where their datasets live: a folder or S3), and
the lab lane.

The lab lane (`SAEDA_TEST_LANE=lab python -m pytest -m "not train"`, in a venv without
the train extra, .ci/run) proves that capture and curation work without the trainer's
packages: it leaves out the test modules that import them, and the tests marked `train`.
"""

from __future__ import annotations

import ast
import os
from collections.abc import Callable, Iterator
from pathlib import Path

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


TRAINER_PACKAGES = {"saeda_model", "torch", "sklearn", "matplotlib", "dask", "distributed"}


def pytest_configure(config: pytest.Config) -> None:
    """SAEDA_TEST_TORCH_THREADS=N runs the suite's own torch work on N intra-op threads
    (fits pick their own, MethodSettings.n_threads): the suite must pass at 1 and at 2."""
    threads = os.environ.get("SAEDA_TEST_TORCH_THREADS")
    if threads:
        import torch

        torch.set_num_threads(int(threads))


def pytest_ignore_collect(collection_path: Path, config: pytest.Config) -> bool | None:
    if os.environ.get("SAEDA_TEST_LANE") != "lab" or collection_path.suffix != ".py":
        return None
    return bool(_imported(collection_path) & TRAINER_PACKAGES) or None


def _imported(path: Path) -> set[str]:
    """Top-level package names a test module imports when it loads, and those of the tests/
    helpers it imports (an import inside a test is that test's: it is marked `train`)."""
    body = ast.parse(path.read_text()).body
    names = {alias.name for node in body if isinstance(node, ast.Import) for alias in node.names}
    names |= {node.module for node in body if isinstance(node, ast.ImportFrom) and node.module and not node.level}
    helpers = {path.parent / f"{n}.py" for n in names} - {path}
    return {n.split(".")[0] for n in names} | set().union(*(_imported(h) for h in helpers if h.is_file()))
