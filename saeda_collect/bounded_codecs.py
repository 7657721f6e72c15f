"""zstd and blosc decoders that refuse a chunk declaring more bytes than its array's chunk holds.

They override zarr's private per-chunk decode hook (`zarr_private.DECODE_HOOK`, checked
against the installed zarr by tests/test_zarr_private.py).

A 98 KB zstd chunk declaring 3 GiB pushed `train` to 3.5 GB: the decoder allocates what
the frame header declares before zarr compares it with the chunk's shape. Both formats
state the decoded size up front (zstd's frame content size, blosc's header nbytes), so
each chunk is checked against shape x itemsize first. `use_bounded_codecs()` makes them
zarr's implementations of "zstd" and "blosc" (zarr's `codecs.*` setting), which every
read through zarr then goes through: session folders, datasets, packs.
"""

from __future__ import annotations

import struct
from typing import Any

import numpy as np
import zarr
from zarr.codecs import BloscCodec, ZstdCodec

_ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"
_FCS_BYTES = (0, 2, 4, 8)  # by the descriptor's top two bits (0 means 1 byte if single-segment)
_DICT_ID_BYTES = (0, 1, 2, 4)


def zstd_declared_size(data: bytes) -> int | None:
    """The frame content size a zstd frame header declares (None if it declares none)."""
    if len(data) < 6 or data[:4] != _ZSTD_MAGIC:
        return None
    descriptor = data[4]
    single_segment = bool(descriptor & 0x20)
    fcs_bytes = _FCS_BYTES[descriptor >> 6] or (1 if single_segment else 0)
    start = 5 + (0 if single_segment else 1) + _DICT_ID_BYTES[descriptor & 0x03]
    if fcs_bytes == 0 or len(data) < start + fcs_bytes:
        return None
    value = int.from_bytes(data[start : start + fcs_bytes], "little")
    return value + 256 if fcs_bytes == 2 else value


def blosc_declared_size(data: bytes) -> int | None:
    """The decompressed size a blosc header declares (bytes 4-8, little-endian)."""
    return struct.unpack_from("<I", data, 4)[0] if len(data) >= 16 else None


def _check(declared: int | None, chunk_spec: Any, codec: str) -> None:
    limit = int(np.prod(chunk_spec.shape)) * chunk_spec.dtype.to_native_dtype().itemsize
    if declared is not None and declared > limit:
        raise ValueError(f"a {codec} chunk declares {declared} decoded bytes, more than its array's chunks hold ({limit}); the data is damaged or crafted")


class BoundedZstdCodec(ZstdCodec):
    def _decode_sync(self, chunk_bytes: Any, chunk_spec: Any) -> Any:
        _check(zstd_declared_size(chunk_bytes.as_numpy_array()[:18].tobytes()), chunk_spec, "zstd")
        return super()._decode_sync(chunk_bytes, chunk_spec)


class BoundedBloscCodec(BloscCodec):
    def _decode_sync(self, chunk_bytes: Any, chunk_spec: Any) -> Any:
        _check(blosc_declared_size(chunk_bytes.as_numpy_array()[:16].tobytes()), chunk_spec, "blosc")
        return super()._decode_sync(chunk_bytes, chunk_spec)


def use_bounded_codecs() -> None:
    for name, codec in (("zstd", BoundedZstdCodec), ("blosc", BoundedBloscCodec)):
        zarr.registry.register_codec(name, codec)  # known to zarr, then chosen for the name
        zarr.config.set({f"codecs.{name}": f"{codec.__module__}.{codec.__qualname__}"})
