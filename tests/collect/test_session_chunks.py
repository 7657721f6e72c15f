"""The writer's own chunk encoding is byte for byte what zarr writes, for every frames codec,
and a session decodes in a zarr-python that has nothing of saeda."""

import json

import numpy as np
import pytest
import zarr
from stock_zarr import run_without_saeda

from saeda_collect.config import simulated_rig
from saeda_collect.devices.base import Frame, SensorInfo
from saeda_collect.session.chunks import COLUMN_COMPRESSORS, COUNTER_COMPRESSORS, ChunkEncoder, frame_compressors, frame_filters, write_file
from saeda_collect.session.reader import Session
from saeda_collect.session.writer import SessionWriter


@pytest.mark.parametrize(
    ("dtype", "shape", "columns"),
    [
        ("uint8", (3, 61, 96), None),
        ("uint16", (3, 60, 160), None),
        ("uint16", (3, 7), None),
        ("int64", (), COLUMN_COMPRESSORS),
        ("int64", (), COUNTER_COMPRESSORS),
    ],
)
def test_encoded_chunks_equal_zarrs_own_and_read_back(tmp_path, dtype, shape, columns):
    rng = np.random.default_rng(0)
    data = rng.integers(0, 2000 if dtype != "uint8" else 255, size=(7, *shape[1:]) if shape else (7,)).astype(dtype)
    codecs = {"compressors": frame_compressors(dtype), "filters": frame_filters(dtype, len(shape))} if shape else {"compressors": columns}
    group = zarr.open_group(tmp_path / "g", mode="w")
    chunks = (3, *shape[1:]) if shape else (3,)
    ours = group.create_array("ours", shape=data.shape, chunks=chunks, dtype=dtype, **codecs)
    theirs = group.create_array("theirs", shape=data.shape, chunks=chunks, dtype=dtype, **codecs)
    theirs[:] = data
    for key, raw in ChunkEncoder(ours).items(data, 0):
        write_file(tmp_path / "g" / key, raw)
        assert raw == (tmp_path / "g" / key.replace("ours/", "theirs/", 1)).read_bytes()
    np.testing.assert_array_equal(zarr.open_array(tmp_path / "g" / "ours")[:], data)
    assert not list((tmp_path / "g").rglob("*.partial"))


def test_wide_frames_are_stored_time_last_and_bit_shuffled_and_bytes_with_zstd_as_they_come():
    (transpose,) = frame_filters("uint16", 3)
    assert transpose.to_dict() == {"name": "transpose", "configuration": {"order": (2, 1, 0)}}
    assert frame_compressors("uint16")[0].to_dict()["configuration"]["shuffle"] == "bitshuffle"
    assert frame_filters("uint8", 3) == ()
    assert frame_compressors("uint8")[0].to_dict()["name"] == "zstd"
    assert all(frame_compressors(dtype)[-1].to_dict()["name"] == "crc32c" for dtype in ("uint8", "uint16"))


def test_wide_chunks_whose_top_bits_are_noise_are_stored_unshuffled_and_read_back(tmp_path):
    """A wet floor's lidar chunk (half the returns invalid codes) is stored unshuffled, a dry
    one bit-shuffled, both in the one array and both read back by zarr."""
    rng = np.random.default_rng(2)
    dry = rng.integers(350, 480, size=(3, 6, 10)).astype("uint16")
    wet = np.where(rng.random(dry.shape) < 1 / 2, np.uint16(65300), dry)
    data = np.concatenate([dry, wet])
    group = zarr.open_group(tmp_path / "g", mode="w")
    array = group.create_array(
        "frames",
        shape=data.shape,
        chunks=(3, 6, 10),
        dtype="uint16",
        compressors=frame_compressors("uint16"),
        filters=frame_filters("uint16", 3),
    )
    items = ChunkEncoder(array).items(data, 0)
    for key, raw in items:
        write_file(tmp_path / "g" / key, raw)
    # Blosc's header, byte 2: 0x01 byte shuffle, 0x04 bit shuffle.
    assert [raw[2] & 0x05 for _, raw in items] == [0x04, 0]
    np.testing.assert_array_equal(zarr.open_array(tmp_path / "g" / "frames")[:], data)


STOCK_ZARR_READER = """
import json, sys
import zarr
root = zarr.open_group(sys.argv[1], mode="r")
print(json.dumps({f"{s}/{a}": [list(root[s][a].shape), int(root[s][a][:].astype("int64").sum())]
                  for s in ("lidar", "radar") for a in ("frames", "stamps_ns", "counter")}))
"""


def test_a_session_decodes_in_a_zarr_without_saeda(tmp_path):
    sensors = {
        "lidar": SensorInfo("sim", "0", "0", (6, 10), "uint16", 5.0, "header", "lidar", "mm", 65300),
        "radar": SensorInfo("sim", "0", "0", (4, 9), "uint8", 3.0, "after_trigger", "radar", "power", None),
    }
    writer = SessionWriter(tmp_path, rig=simulated_rig(), sensors=sensors, task="floor", label="tiles")
    t0 = writer.backdate(5.0)
    rng = np.random.default_rng(1)
    for sensor, info in sensors.items():
        for i in range(int(info.fps * 4) + 2):  # whole chunks, then a short last one
            # uint16 values up to 51,054, a third of them with the top bit set: the lidar's chunks stored either way.
            writer.add(
                sensor,
                Frame(
                    rng.integers(0, 255, info.shape).astype(info.dtype) * (1 + 200 * (info.dtype == "uint16")),
                    t0 + int(i * 1e9 / info.fps),
                    i,
                ),
            )
    session = Session(writer.close())
    proc = run_without_saeda(STOCK_ZARR_READER, str(session.path), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    seen = json.loads(proc.stdout)
    for sensor in sensors:
        for name in ("frames", "stamps_ns", "counter"):
            values = session.array(sensor, name)[:]
            assert seen[f"{sensor}/{name}"] == [list(values.shape), int(values.astype("int64").sum())]
