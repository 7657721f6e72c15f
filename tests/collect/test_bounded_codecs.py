"""A compressed chunk is refused before it inflates beyond its chunk: one declaring more decoded
bytes than its chunk holds, a zstd frame declaring none, a gzip stream inflating past it, and
any codec whose output saeda cannot bound."""

from __future__ import annotations

import gzip
import json
import struct
import tracemalloc
from pathlib import Path

import numcodecs
import numpy as np
import pytest
import zarr
from bombs import traced_peak, zstd_frame_without_size
from cli_checks import refused, runner
from dataset_helpers import make_session
from session_codecs import write_with_previous_codecs

from saeda_collect.bounded_codecs import UnboundedCodecError, blosc_declared_size, use_bounded_codecs, zstd_declared_size
from saeda_collect.cli.main import app
from saeda_collect.session.reader import Session
from saeda_collect.session.repair import chunk_file
from saeda_collect.session.verify import verify

BOMB = 3 << 30  # 3 GiB of zeros, as the crafted chunk declared


@pytest.mark.parametrize("size", [0, 100, 300, 70_000, 5 << 20])
def test_declared_sizes_are_read_from_real_headers(size):
    data = np.zeros(size, np.uint8).tobytes()
    assert zstd_declared_size(numcodecs.Zstd(level=3).encode(data)) == size
    assert blosc_declared_size(numcodecs.Blosc(cname="zstd", clevel=1).encode(data)) == size


def replace_chunk(session: Path, sensor: str, index: int, payload: bytes, name: str = "frames") -> None:
    """Put `payload` (compressed, checksummed as the session's arrays are) in place of a chunk."""
    import google_crc32c

    array = zarr.open_array(session / sensor / name, mode="r")
    chunk_file(array, session / sensor / name, index).write_bytes(payload + struct.pack("<I", google_crc32c.value(payload)))


def zstd_bomb(n: int) -> bytes:
    return numcodecs.Zstd(level=19).encode(np.zeros(n, np.uint8).tobytes())


def blosc_bomb(n: int) -> bytes:
    return numcodecs.Blosc(cname="zstd", clevel=9, shuffle=numcodecs.Blosc.BITSHUFFLE).encode(np.zeros(n, np.uint8).tobytes())


@pytest.mark.parametrize(
    ("sensor", "previous_codecs", "encode", "declared"),
    [
        ("radar", False, zstd_bomb, BOMB),  # uint8 frames: zstd
        ("lidar", False, blosc_bomb, 1 << 30),  # uint16 frames: transposed, then blosc (which declares at most 2 GiB)
        ("lidar", True, blosc_bomb, 1 << 30),  # sessions written before: blosc, not transposed
    ],
)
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


# Issue 20 part 5: a zstd frame declaring no size, gzip, and codecs that cannot be bounded.

INFLATED = 64 << 20  # what each crafted chunk below inflates to: 64 MiB from at most 64 KB


def set_codecs(session: Path, key: str, codecs: list[dict]) -> None:
    """Rewrite the codecs an array's zarr.json names (as a crafted session would)."""
    meta = session / key / "zarr.json"
    doc = json.loads(meta.read_text())
    doc["codecs"] = codecs
    meta.write_text(json.dumps(doc))


def test_the_crafted_frame_is_a_zstd_frame_declaring_no_size():
    frame = zstd_frame_without_size(4 << 17)
    assert zstd_declared_size(frame) is None
    assert numcodecs.Zstd().decode(frame) == bytes(4 << 17)  # what an unbounded decoder makes of it


@pytest.fixture
def session(tmp_path) -> Path:
    return make_session(tmp_path, "tiles", 3.0)


def test_a_zstd_frame_declaring_no_size_is_refused_without_inflating_it(session):
    payload = zstd_frame_without_size(INFLATED)
    assert len(payload) < 64 << 10
    replace_chunk(session, "lidar", 0, payload, name="counter")  # the counters are zstd-3: the probe's chunk
    problems, peak = traced_peak(lambda: verify(session))
    assert any("lidar/counter: chunk 0" in p and "declares no decoded size" in p for p in problems), problems
    assert peak < 8 << 20, peak  # before: the frame inflated (1 GB of zeros: 2.24 GB for `session verify`)
    with pytest.raises(ValueError, match="declares no decoded size"):
        Session(session).counter("lidar")


@pytest.mark.slow
def test_dataset_add_refuses_a_zstd_frame_declaring_no_size_in_one_line(session, tmp_path):
    replace_chunk(session, "lidar", 0, zstd_frame_without_size(INFLATED), name="counter")
    assert runner.invoke(app, ["dataset", "init", str(tmp_path / "ds"), "--task", "floor"]).exit_code == 0
    out, peak = traced_peak(lambda: refused(["dataset", "add", tmp_path / "ds", session], ["lidar/counter", "declares no decoded size"]))
    assert peak < 32 << 20, peak  # before: 2.27 GB


def gzip_members(data: bytes, parts: int = 1) -> bytes:
    step = -(-len(data) // parts)
    return b"".join(gzip.compress(data[i : i + step], compresslevel=9) for i in range(0, len(data), step))


@pytest.mark.parametrize("parts", [1, 3])
def test_gzip_chunks_read_back_exactly_through_the_bounded_decoder(tmp_path, parts):
    use_bounded_codecs()
    array = zarr.create_array(tmp_path / "a", shape=(6, 5), chunks=(3, 5), dtype="uint16", compressors=(zarr.codecs.GzipCodec(level=1),))
    data = np.arange(30, dtype="<u2").reshape(6, 5)
    array[:] = data
    for i in range(2):  # each chunk as gzip members that follow one another, which gzip readers join
        (tmp_path / "a" / "c" / str(i) / "0").write_bytes(gzip_members(data[3 * i : 3 * i + 3].tobytes(), parts))
    np.testing.assert_array_equal(zarr.open_array(tmp_path / "a", mode="r")[:], data)


def test_a_gzip_chunk_inflating_past_its_chunk_is_refused_without_inflating_it(session):
    set_codecs(session, "radar/frames", [{"name": "bytes"}, {"name": "gzip", "configuration": {"level": 9}}, {"name": "crc32c"}])
    payload = gzip.compress(bytes(INFLATED), compresslevel=9)
    assert len(payload) < 128 << 10
    replace_chunk(session, "radar", 0, payload)
    problems, peak = traced_peak(lambda: verify(session))
    assert any("radar/frames: chunk 0" in p and "inflates past" in p for p in problems), problems
    assert peak < 8 << 20, peak  # before: gzip inflated it all (a 1 MB chunk: 2.24 GB)


@pytest.mark.parametrize(
    "codec",
    [
        {"name": "numcodecs.zlib", "configuration": {"level": 1}},
        {"name": "numcodecs.bz2", "configuration": {"level": 1}},
        {"name": "numcodecs.lzma", "configuration": {}},
        {"name": "numcodecs.lz4", "configuration": {}},
        {"name": "numcodecs.zstd", "configuration": {"level": 1}},
        {"name": "numcodecs.gzip", "configuration": {"level": 1}},
    ],
)
@pytest.mark.filterwarnings("ignore:Numcodecs codecs are not in the Zarr version 3")
def test_a_codec_saeda_cannot_bound_is_refused_by_every_session_reader(session, tmp_path, codec):
    set_codecs(session, "radar/frames", [{"name": "bytes"}, codec])
    name = codec["name"]
    refused(["session", "verify", session], ["radar/frames", name])
    assert runner.invoke(app, ["dataset", "init", str(tmp_path / "ds"), "--task", "floor"]).exit_code == 0
    refused(["dataset", "add", tmp_path / "ds", session], ["radar/frames", name])
    with pytest.raises(UnboundedCodecError, match=name):
        zarr.open_array(session / "radar" / "frames", mode="r")


def test_sharded_arrays_are_refused(tmp_path):
    use_bounded_codecs()
    with pytest.raises(UnboundedCodecError, match="sharding_indexed"):
        zarr.create_array(tmp_path / "a", shape=(4,), chunks=(2,), shards=(4,), dtype="uint8")
