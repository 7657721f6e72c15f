"""A real S3 server on 127.0.0.1 for the tests (moto's), and datasets on it.

The server speaks the S3 wire protocol (conditional writes included, which Icechunk's
commits rely on); nothing reaches the network. It checks every request's signature
against the IAM key it issued at start, so wrong credentials are refused as by AWS.
Its PUTs are atomic, as S3's are (`_atomic_puts`).
"""

from __future__ import annotations

import itertools
import json
import logging
import os
import socket
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import boto3
from moto import settings as moto_settings
from moto.s3.responses import S3Response
from moto.server import ThreadedMotoServer

REGION = "us-east-1"
_buckets = itertools.count()
logging.getLogger("werkzeug").setLevel(logging.ERROR)  # one line per request otherwise
_ONE_PUT_AT_A_TIME = threading.Lock()


def _atomic_puts() -> None:
    """moto checks a PUT's If-Match / If-None-Match, then stores the object: two steps, so
    of two racing conditional PUTs (two Icechunk commits to one branch) both could pass and
    the later overwrite the earlier, where S3 fails one. A concurrent `label set` on S3 once
    lost its label in CI (exit 0), which this race explains (docs/decisions.md, D-19). One
    PUT at a time in the server gives S3's rule."""
    put = S3Response.put_object
    if getattr(put, "atomic", False):
        return

    def atomic_put(self: S3Response) -> object:
        with _ONE_PUT_AT_A_TIME:
            return put(self)

    atomic_put.atomic = True
    S3Response.put_object = atomic_put


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class S3Server:
    url: str
    key_id: str
    secret: str

    def env(self) -> dict[str, str]:
        """The AWS variables saeda reads, pointing at this server."""
        return {"AWS_ACCESS_KEY_ID": self.key_id, "AWS_SECRET_ACCESS_KEY": self.secret, "AWS_REGION": REGION, "AWS_ENDPOINT_URL": self.url}

    def client(self):
        return boto3.client(
            "s3", endpoint_url=self.url, region_name=REGION, aws_access_key_id=self.key_id, aws_secret_access_key=self.secret
        )

    def new_bucket(self) -> str:
        name = f"lab-{next(_buckets)}-{os.getpid()}"
        self.client().create_bucket(Bucket=name)
        return name


@contextmanager
def s3_server() -> Iterator[tuple[ThreadedMotoServer, S3Server]]:
    """Start moto's server on a free port, issue an IAM key, and stop the server after.
    (moto's request count is per process: one such server per test process.)"""
    moto_settings.INITIAL_NO_AUTH_ACTION_COUNT = 3  # the three calls that make the IAM user
    _atomic_puts()
    port = free_port()
    server = ThreadedMotoServer(ip_address="127.0.0.1", port=port, verbose=False)
    server.start()
    try:
        url = f"http://127.0.0.1:{port}"
        yield server, S3Server(url, *_issue_keys(url))
    finally:
        server.stop()


def _issue_keys(url: str) -> tuple[str, str]:
    iam = boto3.client("iam", endpoint_url=url, region_name=REGION, aws_access_key_id="bootstrap", aws_secret_access_key="bootstrap")
    iam.create_user(UserName="lab")
    policy = {"Version": "2012-10-17", "Statement": [{"Effect": "Allow", "Action": "*", "Resource": "*"}]}
    iam.put_user_policy(UserName="lab", PolicyName="all", PolicyDocument=json.dumps(policy))
    key = iam.create_access_key(UserName="lab")["AccessKey"]
    return key["AccessKeyId"], key["SecretAccessKey"]
