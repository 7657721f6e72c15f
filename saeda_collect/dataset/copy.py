"""Copy one zarr array into a dataset group as stored bytes, hashing its decoded chunks.

The target gets the source's exact codecs, so each encoded chunk object is
copied as it is (no re-compression, which is most of a plain zarr copy's cost);
the chunk hashes are taken from the decoded source, the data a reader sees.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Any

import zarr

from saeda_collect.dataset.integrity import batches, chunk_hashes
from saeda_collect.errors import DatasetError
from saeda_collect.zarr_private import buffer_prototype, sync


def _same_codecs(source: zarr.Array[Any], group: zarr.Group, name: str) -> zarr.Array[Any]:
    if source.serializer is None:  # zarr v2: a session folder is zarr v3, and so is a dataset
        raise DatasetError(f"{source.path}: a zarr v2 array; only zarr v3 arrays are copied")
    return group.create_array(
        name,
        shape=source.shape,
        chunks=source.chunks,
        dtype=source.dtype,
        fill_value=source.fill_value,
        serializer=source.serializer,
        compressors=source.compressors,
        filters=source.filters,
    )


async def _copy_chunks(source: zarr.Array[Any], target: zarr.Array[Any], first: int, count: int) -> None:
    """Copy the stored objects of chunks first..first+count-1 along axis 0 (others are 0)."""
    prototype = buffer_prototype()
    rest = (0,) * (len(source.shape) - 1)

    async def one(i: int) -> None:
        key = source.metadata.encode_chunk_key((i, *rest))
        value = await source.store_path.store.get(f"{source.path}/{key}", prototype)
        if value is not None:  # an unwritten chunk reads as the fill value in both
            await target.store_path.store.set(f"{target.path}/{key}", value)

    await asyncio.gather(*(one(i) for i in range(first, first + count)))


def copy_array(source: zarr.Array[Any], group: zarr.Group, name: str, on_rows: Callable[[int], None] | None = None) -> list[str]:
    """Copy `source` into `group[name]` (same shape, chunks, codecs); returns its chunk hashes."""
    target = _same_codecs(source, group, name)
    length = source.chunks[0]
    hashes: list[str] = []
    for start, rows in batches(source):
        hashes += chunk_hashes(rows, length)
        sync(_copy_chunks(source, target, start // length, -(-len(rows) // length)))
        if on_rows is not None:
            on_rows(len(rows))
    return hashes
