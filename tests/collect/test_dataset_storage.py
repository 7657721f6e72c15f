"""Datasets on S3 (a real moto server on 127.0.0.1): one-line errors within seconds, a
server that stops mid-add, and the retry of a commit that lost a race."""

from __future__ import annotations

import functools
import http.server
import os
import re
import socket
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import pytest
import zarr
from cli_checks import refused
from dataset_helpers import build_dataset, make_session
from s3_server import free_port
from stalling_proxy import StallingProxy

from saeda_collect.dataset import deadlines, open_version
from saeda_collect.dataset.deadlines import REQUEST_TIMEOUT_S
from saeda_collect.dataset.repo import Draft, commit_change, open_repository, read_dataset, write_dataset
from saeda_collect.dataset.storage import location
from saeda_collect.errors import DatasetError, StorageTimeoutError

SAEDA = str(Path(sys.executable).with_name("saeda"))
BOUND_S = 30  # a hang, not a slow answer: the errors below come back in about a second


def saeda(*args, env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run([SAEDA, *map(str, args)], capture_output=True, text=True, env=env, timeout=BOUND_S)


def one_line_error(result: subprocess.CompletedProcess, *needles: str) -> str:
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr[-2000:]
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and all(n in lines[0] for n in needles), lines
    return lines[0]


@pytest.mark.slow
def test_wrong_bucket_credentials_and_endpoint_are_one_line_each_and_no_secret_is_printed(tmp_path, s3_env):
    bucket = s3_env.new_bucket()
    ds, _ = build_dataset(tmp_path, ["tiles"], 10.0, at=f"s3://{bucket}/ds")
    env = dict(os.environ)
    assert saeda("dataset", "info", f"{ds}@1.0.0", env=env).returncode == 0
    secret = env["AWS_SECRET_ACCESS_KEY"]
    cases = [
        ({"AWS_SECRET_ACCESS_KEY": "not-the-secret"}, f"{ds}@1.0.0", ("S3 refused the credentials", "SignatureDoesNotMatch")),
        ({"AWS_ACCESS_KEY_ID": "AKIAUNKNOWN0000000"}, f"{ds}@1.0.0", ("S3 refused the credentials", "InvalidAccessKeyId")),
        ({"AWS_ACCESS_KEY_ID": ""}, f"{ds}@1.0.0", ("no S3 credentials", "AWS_ACCESS_KEY_ID")),
        ({}, f"s3://no-such-bucket-{bucket}/ds@1.0.0", ("the bucket does not exist",)),
        ({}, f"s3://{bucket}/elsewhere", ("not a dataset repository", "saeda dataset init")),
        ({"AWS_ENDPOINT_URL": f"http://127.0.0.1:{free_port()}"}, f"{ds}@1.0.0", ("cannot reach http://127.0.0.1", "AWS_ENDPOINT_URL")),
        ({}, "s3://UPPER_case/ds", ("not s3://BUCKET/PREFIX",)),
    ]
    for change, target, needles in cases:
        started = time.monotonic()
        line = one_line_error(saeda("dataset", "info", target, env=env | change), *needles)
        assert secret not in line and time.monotonic() - started < BOUND_S
    assert "not-the-secret" not in one_line_error(saeda("label", "show", f"{ds}@1.0.0", env=env | cases[0][0]))


@pytest.mark.slow
def test_a_server_that_stops_mid_add_leaves_the_version_and_a_rerun_completes(tmp_path, s3_env):
    from s3_server import ThreadedMotoServer

    bucket = s3_env.new_bucket()
    ds, _ = build_dataset(tmp_path, ["tiles"], 10.0, tag=None, at=f"s3://{bucket}/ds")
    big = make_session(tmp_path / "more", "leather", 240.0, seed=3)
    port = free_port()  # a second listener on the same in-process store: stopping it is the server going away
    doomed = ThreadedMotoServer(ip_address="127.0.0.1", port=port, verbose=False)
    doomed.start()
    env = dict(os.environ) | {"AWS_ENDPOINT_URL": f"http://127.0.0.1:{port}"}
    chunks_before = _chunks(s3_env, bucket)
    proc = subprocess.Popen([SAEDA, "dataset", "add", ds, str(big)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        deadline = time.monotonic() + 60
        while _chunks(s3_env, bucket) == chunks_before and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _chunks(s3_env, bucket) > chunks_before, "the upload never started"
    finally:
        doomed.stop()
    _, stderr = proc.communicate(timeout=180)
    assert proc.returncode == 2 and "Traceback" not in stderr and len(stderr.strip().splitlines()) == 1, stderr[-2000:]
    assert len(open_version(ds).sessions()) == 1  # the previous head, untouched
    rerun = saeda("dataset", "add", ds, big, env=dict(os.environ))
    assert rerun.returncode == 0, rerun.stderr
    assert len(open_version(ds).sessions()) == 2


def _chunks(s3, bucket: str) -> int:
    return s3.client().list_objects_v2(Bucket=bucket, Prefix="ds/chunks/").get("KeyCount", 0)


@pytest.mark.slow
def test_a_commit_that_loses_a_race_is_applied_again_to_the_winners_head(tmp_path, dataset_at):
    ds, _ = build_dataset(tmp_path, ["tiles"], 10.0, tag=None, at=dataset_at("ds"))
    tries = []

    def note(draft: Draft) -> str:
        record = read_dataset(draft.root, ds)
        if not tries:  # another writer commits between our read and our commit
            other = open_repository(ds).writable_session("main")
            root = zarr.open_group(other.store, mode="r+")
            theirs = read_dataset(root, ds)
            write_dataset(root, replace(theirs, split_params={**theirs.split_params, "seed": 7}), ds)
            other.commit("the other writer")
        tries.append(record.split_params["seed"])
        write_dataset(draft.root, replace(record, split_params={**record.split_params, "n_blocks": 12}), ds)
        return "mine"

    result, snapshot = commit_change(ds, "my change", note)
    head = open_version(ds).record.split_params
    assert tries == [0, 7] and result == "mine" and snapshot  # the second try read the winner's head
    assert (head["seed"], head["n_blocks"]) == (7, 12)  # both changes landed


def test_s3_paths_are_checked_before_any_request():
    with pytest.raises(DatasetError, match="not s3://BUCKET/PREFIX"):
        location("s3://bucket/../up")
    with pytest.raises(DatasetError, match="not s3://BUCKET/PREFIX"):
        location("s3://bucket")
    assert str(location("s3://lab-data/floor/ds/")) == "s3://lab-data/floor/ds"


@pytest.mark.train
@pytest.mark.slow
def test_train_and_review_read_a_version_on_s3_and_no_secret_reaches_the_run(tmp_path, s3_env):
    from typer.testing import CliRunner

    from saeda_collect.cli.main import app

    ds, _ = build_dataset(tmp_path, ["tiles", "leather"], 20.0, at=f"s3://{s3_env.new_bucket()}/ds")
    run = tmp_path / "run"
    args = ["train", f"{ds}@1.0.0", "--method", "target-only", "--labelled-per-class", "2", "--epochs", "2", "--out", str(run)]
    trained = CliRunner().invoke(app, args)
    assert trained.exit_code == 0, trained.output
    assert f"{ds}@1.0.0" in (run / "config.json").read_text()
    for secret in (s3_env.secret, s3_env.key_id):
        assert all(secret.encode() not in f.read_bytes() for f in run.iterdir())
    reviewed = CliRunner().invoke(app, ["review", f"{ds}@1.0.0", "--out", str(tmp_path / "r.rrd")])
    assert reviewed.exit_code == 0, reviewed.output
    assert (tmp_path / "r.rrd").stat().st_size > 0


# Servers that stop answering, or are not S3 (issue 20 part 5): one line naming the endpoint.


def never_accepting() -> tuple[socket.socket, str]:
    """A listener whose connections the kernel takes and no one ever accepts."""
    listener = socket.create_server(("127.0.0.1", 0))
    return listener, f"http://127.0.0.1:{listener.getsockname()[1]}"


@pytest.mark.slow
@pytest.mark.timing
def test_an_endpoint_that_takes_the_connection_but_never_answers_is_one_line_within_seconds(s3_env):
    """A listener that never accepts waited 43 s, then said "dispatch failure"; a stopped
    server (kill -STOP) held `dataset info` with no limit."""
    env = dict(os.environ)
    with StallingProxy(s3_env.url) as stalled:
        stalled.stall()
        listener, silent = never_accepting()
        with listener:
            for endpoint in (silent, stalled.url):
                started = time.monotonic()
                one_line_error(
                    saeda("dataset", "info", f"s3://{s3_env.new_bucket()}/ds", env=env | {"AWS_ENDPOINT_URL": endpoint}),
                    endpoint,
                    "no answer within 3 s",
                    "AWS_ENDPOINT_URL",
                )
                assert time.monotonic() - started < BOUND_S


@pytest.mark.slow
def test_https_to_an_http_server_and_an_http_server_that_is_not_s3_say_what_they_are(tmp_path, s3_env):
    env = dict(os.environ)
    https = s3_env.url.replace("http://", "https://")
    one_line_error(
        saeda("dataset", "info", f"s3://{s3_env.new_bucket()}/ds", env=env | {"AWS_ENDPOINT_URL": https}),
        https,
        "does not speak https",
        "http://",
    )  # it took 30 s, then "dispatch failure"
    files = http.server.ThreadingHTTPServer(
        ("127.0.0.1", 0), functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(tmp_path))
    )
    threading.Thread(target=files.serve_forever, daemon=True).start()
    try:
        plain = f"http://127.0.0.1:{files.server_port}"
        one_line_error(
            saeda("dataset", "info", "s3://lab/ds", env=env | {"AWS_ENDPOINT_URL": plain}),
            plain,
            "is not an S3 server",
            "SimpleHTTP",
            "AWS_ENDPOINT_URL",
        )  # it said "service error"
    finally:
        files.shutdown()


@pytest.mark.slow
@pytest.mark.timing
def test_a_server_that_stops_answering_mid_add_is_one_line_naming_it_and_a_rerun_completes(tmp_path, s3_env):
    """The proxy stalls once the upload has begun, as a server stopped with SIGSTOP: the add
    waited 460 s; now each request has REQUEST_TIMEOUT_S."""
    bucket = s3_env.new_bucket()
    ds, _ = build_dataset(tmp_path, ["tiles"], 10.0, tag=None, at=f"s3://{bucket}/ds")
    big = make_session(tmp_path / "more", "leather", 240.0, seed=3)
    chunks_before = _chunks(s3_env, bucket)
    with StallingProxy(s3_env.url) as proxy:
        env = dict(os.environ) | {"AWS_ENDPOINT_URL": proxy.url}
        proc = subprocess.Popen([SAEDA, "dataset", "add", ds, str(big)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        deadline = time.monotonic() + 60
        while _chunks(s3_env, bucket) == chunks_before and time.monotonic() < deadline:
            time.sleep(0.02)
        proxy.stall()
        stalled_at = time.monotonic()
        _, stderr = proc.communicate(timeout=REQUEST_TIMEOUT_S + BOUND_S)
        waited = time.monotonic() - stalled_at
    assert proc.returncode == 2 and "Traceback" not in stderr and len(stderr.strip().splitlines()) == 1, stderr[-2000:]
    assert proxy.url in stderr and "no answer" in stderr, stderr
    assert waited < REQUEST_TIMEOUT_S + BOUND_S, waited
    assert len(open_version(ds).sessions()) == 1  # the previous head, untouched
    assert saeda("dataset", "add", ds, big, env=dict(os.environ)).returncode == 0
    assert len(open_version(ds).sessions()) == 2


@pytest.mark.slow
def test_a_repository_call_past_its_deadline_names_the_endpoint(tmp_path, s3_env, monkeypatch):
    """Both kinds of request: Icechunk's blocking calls (tags) and the zarr store's chunk reads."""
    with StallingProxy(s3_env.url) as proxy:
        monkeypatch.setenv("AWS_ENDPOINT_URL", proxy.url)
        ds, _ = build_dataset(tmp_path, ["tiles"], 10.0, at=f"s3://{s3_env.new_bucket()}/ds")
        repo, version = open_repository(ds), open_version(f"{ds}@1.0.0")
        monkeypatch.setattr(deadlines, "REQUEST_TIMEOUT_S", 1.0)
        proxy.stall()
        with pytest.raises(StorageTimeoutError, match=re.escape(proxy.url)):
            repo.list_tags()
        with pytest.raises(StorageTimeoutError, match="no answer"):
            version.window_frames(version.sessions()[0], 0)


@pytest.mark.slow
def test_a_repository_holding_no_dataset_is_one_line_without_a_repr(tmp_path, dataset_at):
    """It printed "No group found in store <icechunk.store.IcechunkStore object at 0x...>"."""
    import icechunk

    target = dataset_at("junk")
    icechunk.Repository.create(location(target).storage)  # a repository, but no dataset in it
    for args in (["dataset", "info", target], ["label", "show", target]):
        out = refused(args, [target, "no saeda dataset"])
        assert "object at 0x" not in out
