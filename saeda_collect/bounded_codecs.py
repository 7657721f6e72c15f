"""Decode only what a chunk may hold: bounded zstd, blosc and gzip, and no other compressor.

A 98 KB zstd chunk declaring 3 GiB pushed `train` to 3.5 GB: a decoder allocates what the
frame header declares (or, with no declared size, whatever the stream inflates to) before
zarr compares it with the chunk's shape. So every array saeda reads goes through
`BoundedCodecPipeline`, which admits the codecs whose output can be bounded by the chunk's
shape x itemsize before it is made, and refuses any other (`UnboundedCodecError`, when the
array is opened):

- zstd: the frame must declare its content size (a frame without one inflated 33 KB into
  1 GB), at most the chunk's bytes;
- blosc: the header's declared size, at most the chunk's bytes;
- gzip: inflated in steps, stopped one byte past the chunk's bytes;
- bytes, transpose and crc32c, which never grow their input.

Every other codec (sharding, vlen, the numcodecs.* family, zarr v2 metadata) is refused.
The per-chunk checks override zarr's private decode hook (`zarr_private.DECODE_HOOK`) and the
pipeline subclasses zarr's own (`zarr_private.CodecPipeline`), both checked against the
installed zarr by tests/collect/test_zarr_private.py. `use_bounded_codecs()` makes the pipeline
zarr's (its `codec_pipeline.path` setting); saeda calls it wherever it opens stored data
(session folders, dataset repositories, packs).
"""

from __future__ import annotations

import dataclasses
import struct
import zlib
from collections.abc import Iterable
from typing import Any

import numpy as np
import zarr
from zarr.codecs import BloscCodec, BytesCodec, Crc32cCodec, GzipCodec, TransposeCodec, ZstdCodec

from saeda_collect.zarr_private import CodecPipeline, as_numpy_array_wrapper

_ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"
_FCS_BYTES = (0, 2, 4, 8)  # by the descriptor's top two bits (0 means 1 byte if single-segment)
_DICT_ID_BYTES = (0, 1, 2, 4)
GZIP_WBITS = 31  # zlib's window bits for the gzip format (zarr's gzip codec writes gzip members)


class UnboundedCodecError(ValueError):
    """An array's codecs include one whose decoded size saeda cannot bound before decoding."""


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


def inflate_within(data: bytes, limit: int, *, wbits: int, what: str) -> bytes:
    """`data` inflated (zlib's formats: `wbits` 31 gzip, 15 zlib), refused as soon as it
    passes `limit` bytes; gzip members that follow one another are joined, as gzip does."""
    out, rest = bytearray(), data
    while rest:
        inflater = zlib.decompressobj(wbits)
        try:
            out += inflater.decompress(rest, limit + 1 - len(out))
        except zlib.error as err:
            raise ValueError(f"a {what} is damaged ({err})") from err
        if len(out) > limit:
            raise ValueError(f"a {what} inflates past {limit} bytes, more than it can hold; the data is damaged or crafted")
        if not inflater.eof:
            raise ValueError(f"a {what} ends before its compressed stream does; the data is damaged")
        rest = inflater.unused_data
    return bytes(out)


def chunk_bytes_limit(chunk_spec: Any) -> int:
    """The decoded bytes of one chunk of an array (shape x itemsize)."""
    return int(np.prod(chunk_spec.shape)) * chunk_spec.dtype.to_native_dtype().itemsize


def _check(declared: int | None, chunk_spec: Any, codec: str) -> None:
    limit = chunk_bytes_limit(chunk_spec)
    if declared is None:
        raise ValueError(
            f"a {codec} chunk declares no decoded size, so what it inflates to cannot be bounded; the data is damaged or crafted"
        )
    if declared > limit:
        raise ValueError(
            f"a {codec} chunk declares {declared} decoded bytes, more than its array's chunks hold ({limit}); the data is damaged or crafted"
        )


class BoundedZstdCodec(ZstdCodec):
    def _decode_sync(self, chunk_bytes: Any, chunk_spec: Any) -> Any:
        _check(zstd_declared_size(chunk_bytes.as_numpy_array()[:18].tobytes()), chunk_spec, "zstd")
        return super()._decode_sync(chunk_bytes, chunk_spec)


class BoundedBloscCodec(BloscCodec):
    def _decode_sync(self, chunk_bytes: Any, chunk_spec: Any) -> Any:
        _check(blosc_declared_size(chunk_bytes.as_numpy_array()[:16].tobytes()), chunk_spec, "blosc")
        return super()._decode_sync(chunk_bytes, chunk_spec)


class BoundedGzipCodec(GzipCodec):
    def _decode_sync(self, chunk_bytes: Any, chunk_spec: Any) -> Any:
        limit = chunk_bytes_limit(chunk_spec)

        def inflate(data: Any) -> bytes:
            return inflate_within(bytes(data), limit, wbits=GZIP_WBITS, what="gzip chunk")

        return as_numpy_array_wrapper(inflate, chunk_bytes, chunk_spec.prototype)


# zarr's compressor -> saeda's bounded one (same settings, same encoding); the rest never grow.
_BOUNDED = {ZstdCodec: BoundedZstdCodec, BloscCodec: BoundedBloscCodec, GzipCodec: BoundedGzipCodec}
_SAFE = (BytesCodec, TransposeCodec, Crc32cCodec, *_BOUNDED.values())
READABLE = ("bytes", "transpose", "crc32c", "zstd", "blosc", "gzip")


def bounded_codec(codec: Any) -> Any:
    """`codec` as saeda decodes it; UnboundedCodecError for a codec it cannot bound."""
    if type(codec) in _SAFE:
        return codec
    if type(codec) in _BOUNDED:
        return _same_settings(_BOUNDED[type(codec)], codec)
    name = codec.to_dict().get("name", type(codec).__name__) if hasattr(codec, "to_dict") else type(codec).__name__
    raise UnboundedCodecError(
        f"codec {name!r} is not one saeda reads (it reads {', '.join(READABLE)}): "
        "what it decodes to cannot be bounded before it is inflated; refused"
    )


def _same_settings(kind: type, codec: Any) -> Any:
    """A `kind` holding `codec`'s fields as they are (blosc's still-tunable typesize included,
    which a round trip through its JSON would fix)."""
    bounded = object.__new__(kind)
    for field in dataclasses.fields(codec):
        object.__setattr__(bounded, field.name, getattr(codec, field.name))
    return bounded


class BoundedCodecPipeline(CodecPipeline):
    """zarr's codec pipeline over `bounded_codec` of each codec (see the module's doc)."""

    @classmethod
    def from_codecs(cls, codecs: Iterable[Any], *, batch_size: int | None = None) -> Any:
        return super().from_codecs([bounded_codec(c) for c in codecs], batch_size=batch_size)


def use_bounded_codecs() -> None:
    """Make every array zarr opens or creates in this process decode through `BoundedCodecPipeline`."""
    path = f"{BoundedCodecPipeline.__module__}.{BoundedCodecPipeline.__qualname__}"
    if zarr.config.get("codec_pipeline.path") != path:
        zarr.registry.register_pipeline(BoundedCodecPipeline)
        zarr.config.set({"codec_pipeline.path": path})
