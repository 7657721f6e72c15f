"""The test S3 server keeps S3's rule that Icechunk's commits rely on: of conditional PUTs
racing on one key (two commits moving one branch's ref.json, If-Match on its ETag), one wins.
"""

from __future__ import annotations

import threading
import time

import pytest
from botocore.exceptions import ClientError
from moto.s3.models import S3Backend

RACERS = 8


def test_of_racing_conditional_puts_one_wins(s3, monkeypatch):
    # moto reads the current object for the If-Match check, then stores: a pause between the
    # two lets every racer pass the check unless PUTs are atomic (all 8 won without it).
    get_object = S3Backend.get_object

    def slow_get_object(self, *args, **kwargs):
        found = get_object(self, *args, **kwargs)
        time.sleep(0.05)
        return found

    monkeypatch.setattr(S3Backend, "get_object", slow_get_object)
    client, bucket = s3.client(), s3.new_bucket()
    etag = client.put_object(Bucket=bucket, Key="ref.json", Body=b"head")["ETag"]
    start, won, refused = threading.Barrier(RACERS), [], []

    def commit(i: int) -> None:
        start.wait()
        try:
            client.put_object(Bucket=bucket, Key="ref.json", Body=f"commit {i}".encode(), IfMatch=etag)
            won.append(i)
        except ClientError as err:
            refused.append(err.response["Error"]["Code"])

    racers = [threading.Thread(target=commit, args=(i,)) for i in range(RACERS)]
    for racer in racers:
        racer.start()
    for racer in racers:
        racer.join()
    assert len(won) == 1 and refused == ["PreconditionFailed"] * (RACERS - 1)
    assert client.get_object(Bucket=bucket, Key="ref.json")["Body"].read() == f"commit {won[0]}".encode()


@pytest.mark.parametrize("condition", [{"IfMatch": '"0000"'}, {"IfNoneMatch": "*"}])
def test_a_put_whose_condition_fails_is_refused(s3, condition):
    client, bucket = s3.client(), s3.new_bucket()
    client.put_object(Bucket=bucket, Key="ref.json", Body=b"head")
    with pytest.raises(ClientError, match="PreconditionFailed"):
        client.put_object(Bucket=bucket, Key="ref.json", Body=b"other", **condition)
    assert client.get_object(Bucket=bucket, Key="ref.json")["Body"].read() == b"head"
