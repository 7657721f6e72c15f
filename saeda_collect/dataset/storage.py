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
import http.client
import os
import re
import ssl
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar, Literal, TypedDict, TypeVar
from urllib.parse import urlsplit

import icechunk

from saeda_collect.addresses import S3_SCHEME
from saeda_collect.dataset.deadlines import Answered, answered
from saeda_collect.errors import DatasetError
from saeda_collect.locks import exclusive

T = TypeVar("T")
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

    is_s3: ClassVar[Literal[False]] = False  # a Literal: `if where.is_s3` tells the two apart

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def __str__(self) -> str:
        return str(self.path)

    @functools.cached_property
    def storage(self) -> icechunk.Storage:
        return icechunk.local_filesystem_storage(str(self.path.resolve()))

    def holds_repository(self) -> bool:
        return (self.path / "refs").is_dir()

    def writers(self) -> AbstractContextManager[None]:
        return exclusive(self.path)

    def config(self) -> icechunk.RepositoryConfig | None:
        return None

    def answered(self, call: Callable[[], T]) -> T:
        return call()  # a folder answers or fails by itself


@dataclass(frozen=True)
class S3Prefix:
    """A dataset under a prefix of an S3 bucket."""

    bucket: str
    prefix: str
    is_s3: ClassVar[Literal[True]] = True

    def __str__(self) -> str:
        return f"{S3_SCHEME}{self.bucket}/{self.prefix}"

    @functools.cached_property
    def settings(self) -> S3Settings:
        return s3_settings(str(self))

    @property
    def endpoint(self) -> str:
        """The URL of the S3 endpoint (AWS's for the region where none is set)."""
        return str(self.settings["endpoint_url"] or f"https://s3.{self.settings['region']}.amazonaws.com")

    @functools.cached_property
    def storage(self) -> icechunk.Storage:
        """Built once per location: the environment read and the endpoint tried once, though
        opening a repository asks first whether one is there."""
        _probe(self.endpoint, str(self), "AWS_ENDPOINT_URL" if self.settings["endpoint_url"] else "AWS_REGION")
        return icechunk.s3_storage(bucket=self.bucket, prefix=self.prefix, **self.settings)

    def holds_repository(self) -> bool:
        with storage_errors(str(self)):
            return bool(self.answered(lambda: icechunk.Repository.exists(self.storage)))

    def answered(self, call: Callable[[], T]) -> T:
        """`call()` (Icechunk) within the request deadline; a repository it returns keeps it (deadlines.py)."""
        value = answered(call, str(self), self.endpoint)
        return Answered(value, str(self), self.endpoint) if isinstance(value, icechunk.Repository) else value  # type: ignore[return-value]

    def writers(self) -> AbstractContextManager[None]:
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
    bucket, _, prefix = str(text)[len(S3_SCHEME) :].partition("/")
    prefix = prefix.rstrip("/")
    if not _BUCKET.fullmatch(bucket) or not _PREFIX.fullmatch(prefix) or ".." in prefix.split("/"):
        raise DatasetError(f"{text}: not s3://BUCKET/PREFIX (a bucket name, then a prefix of letters, digits, '.', '_', '-' and '/')")
    return S3Prefix(bucket, prefix)


class S3Settings(TypedDict):
    """The keyword arguments of icechunk.s3_storage that the environment gives."""

    region: str
    endpoint_url: str | None
    allow_http: bool
    force_path_style: bool
    access_key_id: str
    secret_access_key: str
    session_token: str | None


def s3_settings(where: str) -> S3Settings:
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


# Endpoints whose answer to the probe had none of S3's marks, and what answered (for error_line).
_NOT_S3: dict[str, str] = {}
_S3_HEADERS = ("x-amz-request-id", "x-amzn-requestid", "x-amz-id-2")
_PROBE_AUTHORIZATION = "AWS4-HMAC-SHA256 Credential=saeda-probe/20260101/us-east-1/s3/aws4_request, SignedHeaders=host, Signature=0"


def _probe(endpoint: str, where: str, setting: str) -> None:
    """One request to the endpoint before Icechunk's, answered within CONNECT_TIMEOUT_S or a
    one-line error naming it: a dead endpoint, a listener that never answers (43 s, then
    "dispatch failure" from Icechunk), https spoken to an http server (30 s). The request
    carries a credential that no server knows, so an S3 server answers 403 at once."""
    url = urlsplit(endpoint)
    port = url.port or (80 if url.scheme == "http" else 443)
    name = f"{url.scheme}://{url.hostname}:{port}"
    kind = http.client.HTTPConnection if url.scheme == "http" else http.client.HTTPSConnection
    connection = kind(url.hostname or "", port, timeout=CONNECT_TIMEOUT_S)
    try:
        connection.request("GET", "/", headers={"Authorization": _PROBE_AUTHORIZATION})
        reply = connection.getresponse()
        if not any(reply.getheader(h) for h in _S3_HEADERS) and "xml" not in (reply.getheader("Content-Type") or ""):
            _NOT_S3[endpoint] = (
                f"HTTP {reply.status} ({reply.getheader('Content-Type', 'no content type')}) from {reply.getheader('Server', 'a server that does not name itself')!r}"
            )
    except ssl.SSLError as err:
        raise DatasetError(
            f"{where}: {name} does not speak https ({err.reason or err}); if it is a plain http server, say http:// in {setting}"
        ) from err
    except TimeoutError as err:
        raise DatasetError(
            f"{where}: {name} took the connection but sent no answer within {CONNECT_TIMEOUT_S:g} s; check {setting} and the server"
        ) from err
    except (OSError, http.client.HTTPException) as err:
        raise DatasetError(
            f"{where}: cannot reach {name} ({getattr(err, 'strerror', None) or err}); check {setting} and the network"
        ) from err
    finally:
        connection.close()


def error_line(err: Exception, where: str) -> str:
    """One line for an Icechunk storage error: S3's own code and message where it sent one."""
    text = str(err)
    found = _SERVICE_ERROR.search(text)
    if found is None:
        first = next((line.strip(" x|") for line in text.splitlines() if line.strip(" x|")), type(err).__name__)
        if _NOT_S3:  # the server is not S3 at all: say what it is
            endpoint, heard = next(iter(_NOT_S3.items()))
            return f"{where}: {endpoint} is not an S3 server (it answered {heard}, with no S3 headers; {first}); check AWS_ENDPOINT_URL"
        return f"{where}: storage error: {first}"
    code, message = found["code"], found["message"] or ""
    if code == "NoSuchBucket":
        return f"{where}: the bucket does not exist ({message}); create it or fix the s3:// path"
    if code in _CREDENTIAL_CODES:
        return (
            f"{where}: S3 refused the credentials ({code}: {message}); check AWS_ACCESS_KEY_ID, AWS_SECRET_ACCESS_KEY and AWS_SESSION_TOKEN"
        )
    return f"{where}: S3 said {code}: {message}"


@contextlib.contextmanager
def storage_errors(where: str) -> Iterator[None]:
    """Icechunk's multi-line storage errors as one DatasetError line (the CLI prints the line)."""
    try:
        yield
    except icechunk.IcechunkError as err:
        raise DatasetError(error_line(err, where)) from err
