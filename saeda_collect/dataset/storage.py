"""Where a dataset lives: a local folder or an S3 prefix (`s3://BUCKET/PREFIX`).

Both are Icechunk storages. They differ in how writers take turns: Icechunk's local
storage is not safe for concurrent commits, so local writers hold a file lock
(`locks.exclusive`) around each commit; on S3 a commit is a conditional write, so
writers run at once and the one that lost the race re-applies its change to the new
head (`repo.commit_change`).

S3 settings come from the standard AWS environment variables only, so nothing secret
is ever part of a path, a dataset, a run folder or a message: AWS_ACCESS_KEY_ID,
AWS_SECRET_ACCESS_KEY, AWS_SESSION_TOKEN, AWS_REGION or AWS_DEFAULT_REGION, and
AWS_ENDPOINT_URL_S3 or AWS_ENDPOINT_URL for an S3-compatible server (path-style
addressing; plain http only where that URL says http://).
"""

from __future__ import annotations

import contextlib
import functools
import os
import re
import socket
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import ContextManager
from urllib.parse import urlsplit

import icechunk

from saeda_collect.errors import DatasetError
from saeda_collect.locks import exclusive
from saeda_collect.targets import S3_SCHEME

DEFAULT_REGION = "us-east-1"
CONNECT_TIMEOUT_S = 3.0  # the SDK's own retries take 10-30 s to give up on a dead endpoint
_BUCKET = re.compile(r"[a-z0-9][a-z0-9.-]{1,61}[a-z0-9]")
_PREFIX = re.compile(r"[A-Za-z0-9._-]+(/[A-Za-z0-9._-]+)*")
# A request fails after this many tries (Icechunk's default of 10, with backoff, is minutes).
_RETRIES = icechunk.StorageRetriesSettings(max_tries=3, initial_backoff_ms=200, max_backoff_ms=2000)
_SERVICE_ERROR = re.compile(r'code: "(?P<code>\w+)"(?:, message: "(?P<message>[^"]*)")?')
_CREDENTIAL_CODES = {"InvalidAccessKeyId", "SignatureDoesNotMatch", "ExpiredToken", "InvalidToken", "AccessDenied", "TokenRefreshRequired"}


class LocalFolder:
    """A dataset in a folder on this machine."""

    is_s3 = False

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def __str__(self) -> str:
        return str(self.path)

    @functools.cached_property
    def storage(self) -> icechunk.Storage:
        return icechunk.local_filesystem_storage(str(self.path.resolve()))

    def holds_repository(self) -> bool:
        return (self.path / "refs").is_dir()

    def writers(self) -> ContextManager[None]:
        return exclusive(self.path)

    def config(self) -> icechunk.RepositoryConfig | None:
        return None


@dataclass(frozen=True)
class S3Prefix:
    """A dataset under a prefix of an S3 bucket."""

    bucket: str
    prefix: str
    is_s3 = True

    def __str__(self) -> str:
        return f"{S3_SCHEME}{self.bucket}/{self.prefix}"

    @functools.cached_property
    def storage(self) -> icechunk.Storage:
        """Built once per location: the environment read and the endpoint tried once, though
        opening a repository asks first whether one is there."""
        settings = s3_settings(str(self))
        _check_reachable(settings["endpoint_url"], settings["region"], str(self))
        return icechunk.s3_storage(bucket=self.bucket, prefix=self.prefix, **settings)

    def holds_repository(self) -> bool:
        with storage_errors(str(self)):
            return bool(icechunk.Repository.exists(self.storage))

    def writers(self) -> ContextManager[None]:
        return contextlib.nullcontext()  # conditional commits: the loser retries (repo.commit_change)

    def config(self) -> icechunk.RepositoryConfig:
        return icechunk.RepositoryConfig(storage=icechunk.StorageSettings(retries=_RETRIES))


Location = LocalFolder | S3Prefix


def location(text: str | Path | Location) -> Location:
    """The dataset location `text` names: `s3://BUCKET/PREFIX` or a local folder."""
    if isinstance(text, (LocalFolder, S3Prefix)):
        return text
    if not str(text).startswith(S3_SCHEME):
        return LocalFolder(text)
    bucket, _, prefix = str(text)[len(S3_SCHEME):].partition("/")
    prefix = prefix.rstrip("/")
    if not _BUCKET.fullmatch(bucket) or not _PREFIX.fullmatch(prefix) or ".." in prefix.split("/"):
        raise DatasetError(f"{text}: not s3://BUCKET/PREFIX (a bucket name, then a prefix of letters, digits, '.', '_', '-' and '/')")
    return S3Prefix(bucket, prefix)


def s3_settings(where: str) -> dict[str, object]:
    """Icechunk's S3 settings from the AWS environment variables; a one-line error naming
    the missing ones (never their values)."""
    env = os.environ
    missing = [k for k in ("AWS_ACCESS_KEY_ID", "AWS_SECRET_ACCESS_KEY") if not env.get(k)]
    if missing:
        raise DatasetError(f"{where}: no S3 credentials; set {' and '.join(missing)} (and AWS_SESSION_TOKEN for temporary ones)")
    endpoint = env.get("AWS_ENDPOINT_URL_S3") or env.get("AWS_ENDPOINT_URL") or None
    if endpoint and urlsplit(endpoint).scheme not in ("http", "https"):
        raise DatasetError(f"{where}: AWS_ENDPOINT_URL {endpoint!r} is not an http:// or https:// URL")
    return {
        "region": env.get("AWS_REGION") or env.get("AWS_DEFAULT_REGION") or DEFAULT_REGION,
        "endpoint_url": endpoint,
        "allow_http": bool(endpoint and endpoint.startswith("http://")),
        "force_path_style": bool(endpoint),  # S3-compatible servers rarely resolve bucket host names
        "access_key_id": env["AWS_ACCESS_KEY_ID"],
        "secret_access_key": env["AWS_SECRET_ACCESS_KEY"],
        "session_token": env.get("AWS_SESSION_TOKEN") or None,
    }


def _check_reachable(endpoint: str | None, region: str, where: str) -> None:
    """A dead endpoint fails here within seconds instead of after the SDK's retries."""
    url = urlsplit(endpoint or f"https://s3.{region}.amazonaws.com")
    port = url.port or (80 if url.scheme == "http" else 443)
    try:
        socket.create_connection((url.hostname or "", port), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as err:
        name = "AWS_ENDPOINT_URL" if endpoint else "AWS_REGION"
        raise DatasetError(f"{where}: cannot reach {url.scheme}://{url.hostname}:{port} ({err.strerror or err}); check {name} and the network") from err


def error_line(err: Exception, where: str) -> str:
    """One line for an Icechunk storage error: S3's own code and message where it sent one."""
    text = str(err)
    found = _SERVICE_ERROR.search(text)
    if found is None:
        first = next((line.strip(" x|") for line in text.splitlines() if line.strip(" x|")), type(err).__name__)
        return f"{where}: storage error: {first}"
    code, message = found["code"], found["message"] or ""
    if code == "NoSuchBucket":
        return f"{where}: the bucket does not exist ({message}); create it or fix the s3:// path"
    if code in _CREDENTIAL_CODES:
        return f"{where}: S3 refused the credentials ({code}: {message}); check AWS_ACCESS_KEY_ID, AWS_SECRET_ACCESS_KEY and AWS_SESSION_TOKEN"
    return f"{where}: S3 said {code}: {message}"


@contextlib.contextmanager
def storage_errors(where: str) -> Iterator[None]:
    """Icechunk's multi-line storage errors as one DatasetError line (the CLI prints the line)."""
    try:
        yield
    except icechunk.IcechunkError as err:
        raise DatasetError(error_line(err, where)) from err
