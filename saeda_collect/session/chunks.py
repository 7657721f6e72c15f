"""Whole chunks encoded by the writer and handed to the store in one call.

zarr's `Array.setitem` costs about 1 ms per chunk even uncompressed (selection,
indexers, a thread hop per codec); the writer only ever writes whole chunks
along the first axis, so it encodes them itself with the array's own codecs
(bytes, little-endian, then the compressor zarr would run) and stores every
encoded chunk of a flush through the array's store in one event-loop call.
The files are the ones zarr would write: any zarr reader decodes them with the
codecs in the array metadata, and the store still writes each one to a
temporary name and renames it.

Every array ends its codecs with zarr's crc32c checksum (4 bytes after each encoded
chunk), so a flipped byte on disk fails the read of that chunk wherever it is read:
`session verify`, `dataset add` (which copies the stored bytes, checksum included,
into the dataset) and every reader of the dataset.
"""

from __future__ import annotations

import asyncio
import struct
from typing import Any

import google_crc32c
import numpy as np
import zarr
from zarr.codecs import BloscCodec, BytesCodec, Crc32cCodec, ZstdCodec

from saeda_collect.zarr_private import buffer_prototype, compressor_encoder

# Frames, by bytes per sample. uint8 radar power: plain zstd (ratio ~4, ~0.15 ms a chunk).
# uint16 lidar depth: zstd-3 (ratio 2.9) costs ~1.5 ms a 17-frame chunk, too much for the
# writer thread at 200x real time; blosc zstd-1 on bit-shuffled 256 KiB blocks: ratio 2.2 at
# ~0.5 ms (lz4 would be 0.2 ms, ratio 1.85). Measured on simulated lidar frames.
CHECKSUM = Crc32cCodec()
BYTE_COMPRESSORS: tuple[Any, ...] = (ZstdCodec(level=3), CHECKSUM)
WIDE_COMPRESSORS: tuple[Any, ...] = (BloscCodec(cname="zstd", clevel=1, shuffle="bitshuffle", blocksize=1 << 18), CHECKSUM)
# Stamps and counters are 8 bytes a frame: compressing them saves less than the call costs.
COLUMN_COMPRESSORS: tuple[Any, ...] = (CHECKSUM,)


def frame_compressors(dtype: str) -> tuple[Any, ...]:
    """The compressors of a frames array of `dtype`."""
    return BYTE_COMPRESSORS if np.dtype(dtype).itemsize == 1 else WIDE_COMPRESSORS


class ChunkEncoder:
    """Encodes whole first-axis chunks of one array exactly as its codecs would."""

    def __init__(self, array: zarr.Array) -> None:
        if not isinstance(array.serializer, BytesCodec) or array.filters:
            raise ValueError(f"{array.path}: the writer encodes only bytes-serialised arrays without filters")
        self.array = array
        self.dtype = array.dtype.newbyteorder("<") if array.dtype.itemsize > 1 else array.dtype
        self.chunk_len = array.chunks[0]
        self.steps = [_encoder(codec, array) for codec in array.compressors]
        store_path = array.async_array.store_path
        self.store, self.prefix = store_path.store, store_path.path
        self.tail = (0,) * (array.ndim - 1)

    def items(self, data: np.ndarray, first_chunk: int) -> list[tuple[str, bytes]]:
        """(store key, encoded bytes) of each chunk of `data`, which starts at chunk `first_chunk`.

        The last chunk may be short (only at close): it is padded with zeros, as zarr pads it.
        """
        out = []
        for k, lo in enumerate(range(0, len(data), self.chunk_len)):
            block = data[lo : lo + self.chunk_len]
            if len(block) < self.chunk_len:
                block = np.concatenate([block, np.zeros((self.chunk_len - len(block), *block.shape[1:]), block.dtype)])
            # zarr hands its compressors the bytes codec's output as flat uint8: so do we.
            raw: Any = np.ascontiguousarray(block, dtype=self.dtype).reshape(-1).view(np.uint8)
            for step in self.steps:
                raw = step(raw)
            raw = raw.tobytes() if isinstance(raw, np.ndarray) else raw  # no compressor: the bytes codec's output
            key = self.array.metadata.encode_chunk_key((first_chunk + k, *self.tail))
            out.append((f"{self.prefix}/{key}", raw))
        return out


def _encoder(codec: Any, array: zarr.Array) -> Any:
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


async def store_all(store: Any, items: list[tuple[str, bytes]]) -> None:
    """Write every (key, bytes) to `store` concurrently."""
    prototype = buffer_prototype()
    await run_all(store.set(key, prototype.buffer.from_bytes(data)) for key, data in items)


async def run_all(steps: Any) -> None:
    """Run the steps concurrently; raise the first failure only once all have ended
    (so nothing is still writing when the caller rolls back)."""
    for outcome in await asyncio.gather(*steps, return_exceptions=True):
        if isinstance(outcome, BaseException):
            raise outcome
