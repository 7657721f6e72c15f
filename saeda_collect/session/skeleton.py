"""A new session's groups and arrays, made by zarr in memory and written as files at once.

Creating a group or an array on zarr's local store costs a hop through its event loop and
a worker thread for every document it reads or writes; a session has nine documents. zarr
makes the same documents in a memory store in one call instead, and `write_file` puts
each in place (a temporary name, then a rename). The root document goes last: a folder
without it is no session, so a process killed while creating one leaves nothing that a
reader takes for a session.
"""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Any

import zarr
from zarr.api.asynchronous import open_group
from zarr.storage import LocalStore, MemoryStore, StorePath

from saeda_collect.session.chunks import write_file
from saeda_collect.session.nodes import listed_value
from saeda_collect.zarr_private import buffer_prototype, sync

ROOT_DOCUMENT = "zarr.json"
# One entry per group: (its attributes, {array name: `create_array` keyword arguments}).
GroupSpecs = dict[str, tuple[dict[str, Any], dict[str, dict[str, Any]]]]


def create_hierarchy(
    path: Path, attributes: dict[str, Any], groups: GroupSpecs
) -> tuple[zarr.Group, dict[str, dict[str, zarr.Array[Any]]]]:
    """Create the root group at `path` (which must hold no zarr hierarchy yet) with `attributes`,
    and its groups and arrays; returns the root and the arrays by group and name."""
    if (path / ROOT_DOCUMENT).exists():
        raise FileExistsError(f"{path}: already holds a zarr hierarchy")
    root, arrays, documents = sync(_made_in_memory(attributes, groups))
    path.mkdir(parents=True, exist_ok=True)
    for key in sorted(documents, key=lambda k: k == ROOT_DOCUMENT):
        write_file(path / key, documents[key])
    store = LocalStore(path)
    on_disk = {name: {key: _array_in(store, a) for key, a in group.items()} for name, group in arrays.items()}
    return zarr.Group(zarr.AsyncGroup(metadata=root.metadata, store_path=StorePath(store, ""))), on_disk


async def _made_in_memory(attributes: dict[str, Any], groups: GroupSpecs) -> tuple[Any, dict[str, dict[str, Any]], dict[str, bytes]]:
    """The root group, the arrays, and every document, made in a memory store: the groups and
    then the arrays each created concurrently."""
    store = MemoryStore()
    root = await open_group(store, mode="w-", attributes=attributes)
    made = await asyncio.gather(*(root.create_group(name, attributes=attrs) for name, (attrs, _) in groups.items()))
    specs = [
        (name, key, group, spec) for (name, (_, arrays)), group in zip(groups.items(), made, strict=True) for key, spec in arrays.items()
    ]
    created = await asyncio.gather(*(group.create_array(key, **spec) for _, key, group, spec in specs))
    arrays: dict[str, dict[str, Any]] = {name: {} for name in groups}
    for (name, key, _, _), array in zip(specs, created, strict=True):
        arrays[name][key] = array
    prototype = buffer_prototype()
    documents = {key: (await listed_value(store, key, prototype)).to_bytes() async for key in store.list()}
    return root, arrays, documents


def _array_in(store: LocalStore, array: Any) -> zarr.Array[Any]:
    """The same array (metadata and config) on `store`."""
    return zarr.Array[Any](
        zarr.AsyncArray(metadata=array.metadata, store_path=StorePath(store, array.store_path.path), config=array.config)
    )
