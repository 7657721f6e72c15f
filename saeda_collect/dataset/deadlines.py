"""Every request to a dataset on S3 is answered within REQUEST_TIMEOUT_S, or the command stops.

Icechunk's S3 client has no read timeout (its `network_stream_timeout_seconds` covers a
stream that stalls, not a reply that never starts): after `kill -STOP` of the server,
`dataset info` waited with no limit and a running `add` 460 s. So saeda puts its own
deadline on each call: Icechunk's blocking calls (open, sessions, commit, tags, history)
run on a helper thread that is waited for at most REQUEST_TIMEOUT_S, and the zarr store of
each session waits as long for each key it reads, writes or lists. A call past its
deadline is a StorageTimeoutError naming the endpoint; the request may still be in flight,
so the console script then leaves at once (cli/main.py), as after any storage failure.

`Answered` wraps what an S3 repository hands back (the repository, its sessions and forks)
so that every call through it has the deadline; a folder's repository needs none.
"""

from __future__ import annotations

import asyncio
import threading
from collections.abc import AsyncIterator, Awaitable, Callable, Iterator
from typing import Any, TypeVar, cast

import icechunk
from zarr.storage import WrapperStore

from saeda_collect.errors import StorageTimeoutError

T = TypeVar("T")
# Longer than any one request of a healthy server (a 16 MiB chunk at 2 MB/s), short enough
# for the README's "within a few seconds" of a server that stopped answering.
REQUEST_TIMEOUT_S = 10.0
_WRAPPED = (icechunk.Repository, icechunk.Session, icechunk.ForkSession)


def answered(call: Callable[[], T], where: str, endpoint: str) -> T:
    """`call()` (a blocking Icechunk call) if it returns within REQUEST_TIMEOUT_S; an iterator
    it returns is read to its end within the same deadline (Icechunk's history is lazy)."""
    outcome: dict[str, Any] = {}

    def run() -> None:
        try:
            value = call()
            outcome["value"] = list(value) if isinstance(value, Iterator) else value
        except BaseException as err:  # handed to the waiting thread as it is
            outcome["error"] = err

    helper = threading.Thread(target=run, name="saeda-storage-call", daemon=True)  # daemon: a stuck one must not hold the exit
    helper.start()
    helper.join(REQUEST_TIMEOUT_S)
    if helper.is_alive():
        raise _timeout(where, endpoint)
    if "error" in outcome:
        raise outcome["error"]
    return cast(T, outcome["value"])  # call()'s value, bar an iterator read out into a list (iterated alike)


def _timeout(where: str, endpoint: str) -> StorageTimeoutError:
    return StorageTimeoutError(
        f"{where}: no answer from {endpoint} within {REQUEST_TIMEOUT_S:g} s (the server stopped answering, "
        "or the network did); the dataset keeps its last whole commit, run the command again"
    )


class Answered:
    """An Icechunk repository, session or fork whose calls must be answered in time; what they
    return is wrapped as well (sessions, forks), and a session's `store` is an AnsweredStore."""

    def __init__(self, target: Any, where: str, endpoint: str) -> None:
        self._target, self._where, self._endpoint = target, where, endpoint

    def __getattr__(self, name: str) -> Any:
        value = getattr(self._target, name)
        if isinstance(value, icechunk.IcechunkStore):
            return AnsweredStore(value, self._where, self._endpoint)
        if not callable(value):
            return value
        return lambda *args, **kwargs: self._wrap(
            answered(lambda: value(*map(unwrapped, args), **{k: unwrapped(v) for k, v in kwargs.items()}), self._where, self._endpoint)
        )

    def _wrap(self, value: Any) -> Any:
        return Answered(value, self._where, self._endpoint) if isinstance(value, _WRAPPED) else value


def unwrapped(value: Any) -> Any:
    """The Icechunk object inside an Answered (Icechunk's own calls take only their own types)."""
    return value._target if isinstance(value, Answered) else value


class AnsweredStore(WrapperStore[icechunk.IcechunkStore]):
    """A session's zarr store whose every read, write and listing step must be answered in time."""

    def __init__(self, store: icechunk.IcechunkStore, where: str, endpoint: str) -> None:
        super().__init__(store)
        self._where, self._endpoint = where, endpoint

    def _with_store(self, store: icechunk.IcechunkStore) -> AnsweredStore:
        return type(self)(store, self._where, self._endpoint)

    @property
    def supports_consolidated_metadata(self) -> bool:
        return self._store.supports_consolidated_metadata

    async def _within(self, awaitable: Awaitable[T]) -> T:
        try:
            return await asyncio.wait_for(awaitable, REQUEST_TIMEOUT_S)
        except TimeoutError as err:
            raise _timeout(self._where, self._endpoint) from err

    async def get(self, *args: Any, **kwargs: Any) -> Any:
        return await self._within(self._store.get(*args, **kwargs))

    async def get_partial_values(self, *args: Any, **kwargs: Any) -> Any:
        return await self._within(self._store.get_partial_values(*args, **kwargs))

    async def exists(self, key: str) -> bool:
        return await self._within(self._store.exists(key))

    async def set(self, *args: Any, **kwargs: Any) -> None:
        await self._within(self._store.set(*args, **kwargs))

    async def set_if_not_exists(self, *args: Any, **kwargs: Any) -> None:
        await self._within(self._store.set_if_not_exists(*args, **kwargs))

    async def delete(self, key: str) -> None:
        await self._within(self._store.delete(key))

    async def is_empty(self, prefix: str) -> bool:
        return await self._within(self._store.is_empty(prefix))

    def list(self) -> AsyncIterator[str]:
        return self._listed(self._store.list())

    def list_prefix(self, prefix: str) -> AsyncIterator[str]:
        return self._listed(self._store.list_prefix(prefix))

    def list_dir(self, prefix: str) -> AsyncIterator[str]:
        return self._listed(self._store.list_dir(prefix))

    async def _listed(self, keys: AsyncIterator[str]) -> AsyncIterator[str]:
        it = keys.__aiter__()
        while True:
            try:
                yield await self._within(it.__anext__())
            except StopAsyncIteration:
                return
