"""The codecs sessions were written with before the current ones, to check those still read."""

from __future__ import annotations

from zarr.codecs import BloscCodec, Crc32cCodec, ZstdCodec

from saeda_collect.session import chunks as session_chunks
from saeda_collect.session import writer as session_writer

# Schema 1.2 until 2026-12-15: radar zstd-3; lidar blosc zstd-1 on bit-shuffled blocks, not
# transposed; counters with the checksum only, as stamps.
PREVIOUS_BYTE_COMPRESSORS = (ZstdCodec(level=3), Crc32cCodec())
PREVIOUS_WIDE_COMPRESSORS = (BloscCodec(cname="zstd", clevel=1, shuffle="bitshuffle", blocksize=1 << 18), Crc32cCodec())


def write_with_previous_codecs(monkeypatch) -> None:
    """Make every SessionWriter created under `monkeypatch` use the previous frames codecs."""
    monkeypatch.setattr(session_chunks, "BYTE_COMPRESSORS", PREVIOUS_BYTE_COMPRESSORS)
    monkeypatch.setattr(session_chunks, "WIDE_COMPRESSORS", PREVIOUS_WIDE_COMPRESSORS)
    monkeypatch.setattr(session_writer, "frame_filters", lambda dtype, ndim: ())
    monkeypatch.setattr(session_writer, "COUNTER_COMPRESSORS", session_chunks.COLUMN_COMPRESSORS)
