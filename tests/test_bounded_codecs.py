"""A compressed chunk declaring more decoded bytes than its chunk holds is refused before it is inflated."""

from __future__ import annotations

import struct
import tracemalloc
from pathlib import Path

import numcodecs
import numpy as np
import pytest
import zarr

from dataset_helpers import make_session
from saeda_collect.bounded_codecs import blosc_declared_size, zstd_declared_size
from saeda_collect.session.reader import Session
from saeda_collect.session.repair import chunk_file
from saeda_collect.session.verify import verify
from session_codecs import write_with_previous_codecs

BOMB = 3 << 30  # 3 GiB of zeros, as the crafted chunk declared


@pytest.mark.parametrize("size", [0, 100, 300, 70_000, 5 << 20])
def test_declared_sizes_are_read_from_real_headers(size):
    data = np.zeros(size, np.uint8).tobytes()
    assert zstd_declared_size(numcodecs.Zstd(level=3).encode(data)) == size
    assert blosc_declared_size(numcodecs.Blosc(cname="zstd", clevel=1).encode(data)) == size


def replace_chunk(session: Path, sensor: str, index: int, payload: bytes) -> None:
    """Put `payload` (compressed, checksummed as the session's arrays are) in place of a chunk."""
    import google_crc32c

    array = zarr.open_array(session / sensor / "frames", mode="r")
    chunk_file(array, session / sensor / "frames", index).write_bytes(payload + struct.pack("<I", google_crc32c.value(payload)))


def zstd_bomb(n: int) -> bytes:
    return numcodecs.Zstd(level=19).encode(np.zeros(n, np.uint8).tobytes())


def blosc_bomb(n: int) -> bytes:
    return numcodecs.Blosc(cname="zstd", clevel=9, shuffle=numcodecs.Blosc.BITSHUFFLE).encode(np.zeros(n, np.uint8).tobytes())


@pytest.mark.parametrize(("sensor", "previous_codecs", "encode", "declared"), [
    ("radar", False, zstd_bomb, BOMB),  # uint8 frames: zstd
    ("lidar", False, blosc_bomb, 1 << 30),  # uint16 frames: transposed, then blosc (which declares at most 2 GiB)
    ("lidar", True, blosc_bomb, 1 << 30),  # sessions written before: blosc, not transposed
])  # fmt: skip
@pytest.mark.slow
def test_a_chunk_declaring_gigabytes_is_refused_without_inflating_it(tmp_path, monkeypatch, sensor, previous_codecs, encode, declared):
    if previous_codecs:
        write_with_previous_codecs(monkeypatch)
    session = make_session(tmp_path, "tiles", 5.0)
    payload = encode(declared)
    assert len(payload) < 1 << 20
    replace_chunk(session, sensor, 1, payload)
    tracemalloc.start()
    problems = verify(session)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert any(f"{sensor}/frames: chunk 1" in p and "declares" in p for p in problems), problems
    assert peak < 200 << 20
    with pytest.raises(ValueError, match="declares"):
        Session(session).frames(sensor)[:]
