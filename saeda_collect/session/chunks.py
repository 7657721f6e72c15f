"""Whole chunks encoded by the writer and written as the files zarr would write.

zarr's `Array.setitem` costs about 1 ms per chunk even uncompressed (selection,
indexers, a thread hop per codec), and its local store hands every file to a
worker thread through its event loop. The writer only ever writes whole chunks
along the first axis of a local folder, so it encodes them itself with the
array's own codecs (transpose, bytes little-endian, then the compressors zarr
would run) and writes each file itself as zarr's local store does: to a
temporary name beside it (`*.partial`, which `session repair` removes), then
renamed into place, so a chunk file is whole or absent whenever the process
dies. Any zarr reader decodes the files with the codecs in the array metadata.

Every array ends its codecs with zarr's crc32c checksum (4 bytes after each encoded
chunk), so a flipped byte on disk fails the read of that chunk wherever it is read:
`session verify`, `dataset add` (which copies the stored bytes, checksum included,
into the dataset) and every reader of the dataset.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import google_crc32c
import numpy as np
import zarr
from zarr.codecs import BloscCodec, BytesCodec, Crc32cCodec, TransposeCodec, ZstdCodec

from saeda_collect.outputs import (
    write_file as write_file,  # re-exported: the session writer and skeleton write through it, tests patch it here
)
from saeda_collect.zarr_private import compressor_encoder

# What an encoder takes: an array of rows, or a list of frames (each one row).
Rows = Sequence[np.ndarray] | np.ndarray

# Frames, by bytes per sample (the measurements behind each choice: docs/decisions.md, D-07).
# uint8 radar power: zstd-1 (levels up to 9 compress these frames no better).
# Wider samples (uint16 lidar depth): the chunk transposed so that each pixel's second of
# samples lies together (a pixel's depth changes less over a second than from one pixel
# to the next), then blosc zstd-1 on the bit-shuffled chunk as one block (one block: one
# pass over the chunk, on the writer's thread only). Plain zstd compresses surfaces where
# the lidar loses many returns better, at twice the cost of this one.
CHECKSUM = Crc32cCodec()
BYTE_COMPRESSORS: tuple[Any, ...] = (ZstdCodec(level=1), CHECKSUM)
WIDE_COMPRESSORS: tuple[Any, ...] = (BloscCodec(cname="zstd", clevel=1, shuffle="bitshuffle", blocksize=1 << 20), CHECKSUM)
# Stamps: 8 bytes a frame whose low bytes are clock noise; zstd saves a few percent of them,
# less than the call costs. Counters are consecutive integers: zstd-3 halves them.
COLUMN_COMPRESSORS: tuple[Any, ...] = (CHECKSUM,)
COUNTER_COMPRESSORS: tuple[Any, ...] = (ZstdCodec(level=3), CHECKSUM)


def frame_compressors(dtype: str) -> tuple[Any, ...]:
    """The compressors of a frames array of `dtype`."""
    return BYTE_COMPRESSORS if np.dtype(dtype).itemsize == 1 else WIDE_COMPRESSORS


def frame_filters(dtype: str, ndim: int) -> tuple[Any, ...]:
    """The filters of a frames array of `dtype` with `ndim` axes (time first): samples
    wider than a byte are stored with the axes reversed, time last."""
    return () if np.dtype(dtype).itemsize == 1 or ndim < 2 else (TransposeCodec(order=_reversed_axes(ndim)),)


def _reversed_axes(ndim: int) -> tuple[int, ...]:
    return tuple(reversed(range(ndim)))


class ChunkEncoder:
    """Encodes whole first-axis chunks of one array exactly as its codecs would."""

    def __init__(self, array: zarr.Array[Any]) -> None:
        if not isinstance(array.serializer, BytesCodec):
            raise ValueError(f"{array.path}: the writer encodes only bytes-serialised arrays")
        self.array = array
        self.time_last = _stored_time_last(array)
        self.dtype = array.dtype.newbyteorder("<") if array.dtype.itemsize > 1 else array.dtype
        self.chunk_len = array.chunks[0]
        self.steps = [_encoder(codec, array) for codec in array.compressors]
        self.prefix = array.async_array.store_path.path
        self.tail = (0,) * (array.ndim - 1)

    def items(self, rows: Rows, first_chunk: int) -> list[tuple[str, bytes]]:
        """(store key, encoded bytes) of each chunk of `rows` (an array, or a list of frames),
        which starts at chunk `first_chunk`.

        The last chunk may be short (only at close): it is padded with zeros, as zarr pads it.
        """
        out = []
        for k, lo in enumerate(range(0, len(rows), self.chunk_len)):
            key = self.array.metadata.encode_chunk_key((first_chunk + k, *self.tail))
            out.append((f"{self.prefix}/{key}", self.encode(rows[lo : lo + self.chunk_len])))
        return out

    def encode(self, rows: Rows) -> bytes:
        """The stored bytes of one chunk's rows (fewer than a chunk only at close)."""
        # zarr hands its compressors the bytes codec's output as flat uint8: so do we.
        raw: Any = np.ascontiguousarray(self._block(rows), dtype=self.dtype).reshape(-1).view(np.uint8)
        for step in self.steps:
            raw = step(raw)
        return raw.tobytes() if isinstance(raw, np.ndarray) else raw  # no compressor: the bytes codec's output

    def _block(self, rows: Rows) -> np.ndarray:
        """One whole chunk of `rows` in the axis order stored, zero rows padding a short one."""
        short = self.chunk_len - len(rows)
        pad = [np.zeros(self.array.shape[1:], self.array.dtype)] * short if short else []
        if self.time_last:
            # Each row's axes reversed, stacked time last in one copy (not stacked, then transposed).
            return np.stack([np.asarray(row).T for row in [*rows, *pad]], axis=-1)
        return np.concatenate([np.asarray(rows), pad]) if pad else np.asarray(rows)


def _stored_time_last(array: zarr.Array[Any]) -> bool:
    """Whether the array stores its axes reversed (its one filter a transpose to time last, as
    `frame_filters` makes it); False without filters. Any other filter is refused."""
    filters = array.filters
    if not filters:
        return False
    if len(filters) == 1 and isinstance(filters[0], TransposeCodec) and tuple(filters[0].order) == _reversed_axes(array.ndim):
        return True
    raise ValueError(f"{array.path}: the writer encodes no filter but a transpose to time last, not {filters!r}")


def _encoder(codec: Any, array: zarr.Array[Any]) -> Any:
    """The encode function of one zarr bytes-to-bytes codec."""
    if isinstance(codec, Crc32cCodec):
        return _append_crc32c
    encode = compressor_encoder(codec)
    if encode is not None:
        return encode
    raise ValueError(f"{array.path}: compressor {codec!r} is not one the writer encodes (zstd, blosc, crc32c)")


def _append_crc32c(data: Any) -> bytes:
    """The bytes followed by their crc32c, little-endian, as zarr's crc32c codec stores them."""
    raw = bytes(data)
    return raw + struct.pack("<I", google_crc32c.value(raw))


def write_files(root: Path, items: list[tuple[str, bytes]]) -> None:
    """Write each (key, bytes) as the file `root/key`, whole or not at all (see `write_file`).

    The first failure stops the rest: nothing is left writing when the caller rolls back."""
    folder = os.fspath(root)
    for key, data in items:
        write_file(f"{folder}/{key}", data)
