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

A bit-shuffled chunk whose samples' top bits are often set (lidar frames of a wet floor,
where a third or more of the returns are the sensor's invalid codes) is stored unshuffled
instead (see NOISY_TOP_BIT_SHARE). Blosc records each chunk's shuffle, type size and block
size in the chunk's own header, and every blosc decoder reads them from there, so such a
chunk decodes with the array's blosc codec like any other; zarr writes only bit-shuffled
ones, so the writer's files match zarr's byte for byte where the choice is bit shuffling.

Every array ends its codecs with zarr's crc32c checksum (4 bytes after each encoded
chunk), so a flipped byte on disk fails the read of that chunk wherever it is read:
`session verify`, `dataset add` (which copies the stored bytes, checksum included,
into the dataset) and every reader of the dataset.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import google_crc32c
import numpy as np
import zarr
from zarr.codecs import BloscCodec, BloscShuffle, BytesCodec, Crc32cCodec, TransposeCodec, ZstdCodec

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
# pass over the chunk, on the writer's thread only). Where the lidar loses many returns, the
# invalid codes (65300, 65400: top bits set, low bits unlike any depth) put their pattern
# into every bit plane. Stored unshuffled instead (zstd-1 over 64 KiB blocks), a wet floor's
# chunk is 7-16% smaller, the more so the more samples are invalid, at 2.5x the time; bit
# shuffling stays smaller up to ~7% invalid (sandpaper 1000) and on every dry floor (<0.5%).
# The writer stores unshuffled only the chunks with NOISY_TOP_BIT_SHARE or more of their
# samples' top bits set, where it saves the most (12-16%): on the simulated wet floors (17-43%
# invalid) a quarter of the chunks, which keeps the files below MCAP's at 1.3x its speed;
# every wet chunk unshuffled would make them 11% smaller at its speed.
CHECKSUM = Crc32cCodec()
BYTE_COMPRESSORS: tuple[Any, ...] = (ZstdCodec(level=1), CHECKSUM)
WIDE_COMPRESSORS: tuple[Any, ...] = (BloscCodec(cname="zstd", clevel=1, shuffle="bitshuffle", blocksize=1 << 20), CHECKSUM)
NOISY_TOP_BIT_SHARE = 1 / 3
UNSHUFFLED_BLOCK_BYTES = 1 << 16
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
    """Encodes whole first-axis chunks of one array as its codecs would (bar the unshuffled
    chunks of NOISY_TOP_BIT_SHARE, which the same codecs decode)."""

    def __init__(self, array: zarr.Array[Any]) -> None:
        if not isinstance(array.serializer, BytesCodec):
            raise ValueError(f"{array.path}: the writer encodes only bytes-serialised arrays")
        self.array = array
        self.dtype = array.dtype.newbyteorder("<") if array.dtype.itemsize > 1 else array.dtype
        self.chunk_len = array.chunks[0]
        self.steps = [_encoder(codec, array) for codec in array.compressors]
        self.prefix = array.async_array.store_path.path
        self.tail = (0,) * (array.ndim - 1)
        # The time-last block is filled in place, chunk after chunk: a new one per chunk cost
        # twice the copy (fresh pages; the compressors are done with it before the next chunk).
        time_last = _stored_time_last(array)
        self.time_last_block = np.empty((*reversed(array.shape[1:]), self.chunk_len), self.dtype) if time_last else None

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
        if self.time_last_block is not None:
            block = self.time_last_block
            for i, row in enumerate(rows):  # each row's axes reversed, into its place time last
                block[..., i] = np.asarray(row).T
            block[..., len(rows) :] = 0
            return block
        short = self.chunk_len - len(rows)
        return np.concatenate([np.asarray(rows), np.zeros((short, *self.array.shape[1:]), self.array.dtype)]) if short else np.asarray(rows)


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
    if isinstance(codec, BloscCodec) and codec.shuffle is BloscShuffle.bitshuffle and codec.typesize > 1:
        return _bit_or_unshuffled(codec)
    encode = compressor_encoder(codec)
    if encode is not None:
        return encode
    raise ValueError(f"{array.path}: compressor {codec!r} is not one the writer encodes (zstd, blosc, crc32c)")


def _bit_or_unshuffled(codec: BloscCodec) -> Any:
    """The encode function of a bit-shuffling blosc codec whose chunks are stored unshuffled
    where their samples' top bits are noise (see NOISY_TOP_BIT_SHARE)."""
    bit_shuffled = compressor_encoder(codec)
    unshuffled = compressor_encoder(replace(codec, shuffle=BloscShuffle.noshuffle, blocksize=UNSHUFFLED_BLOCK_BYTES))
    if bit_shuffled is None or unshuffled is None:  # blosc is one of the codecs compressor_encoder knows
        raise ValueError(f"blosc {codec!r}: no encoder for it in this zarr")
    # Every 8th sample's most significant byte (little-endian: the last of its bytes) is enough to tell.
    stride = 8 * codec.typesize

    def encode(data: np.ndarray) -> bytes:
        top_bits_set = np.count_nonzero(data[codec.typesize - 1 :: stride] & 0x80)
        chosen = unshuffled if top_bits_set >= NOISY_TOP_BIT_SHARE * (len(data) // stride) else bit_shuffled
        return bytes(chosen(data))

    return encode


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
