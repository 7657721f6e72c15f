"""Fixtures shared by the dataset tests: where their datasets live (a folder or S3)."""

from __future__ import annotations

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
