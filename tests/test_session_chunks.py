"""The writer's own chunk encoding is byte for byte what zarr writes, for every frames codec."""

import numpy as np
import pytest
import zarr

from saeda_collect.session.chunks import COLUMN_COMPRESSORS, ChunkEncoder, frame_compressors


@pytest.mark.parametrize(
    ("dtype", "shape"),
    [("uint8", (3, 61, 96)), ("uint16", (3, 60, 160)), ("int64", ())],
)
def test_encoded_chunks_equal_zarrs_own_and_read_back(tmp_path, dtype, shape):
    rng = np.random.default_rng(0)
    data = rng.integers(0, 2000 if dtype != "uint8" else 255, size=(7, *shape[1:]) if shape else (7,)).astype(dtype)
    compressors = frame_compressors(dtype) if shape else COLUMN_COMPRESSORS
    group = zarr.open_group(tmp_path / "g", mode="w")
    chunks = (3, *shape[1:]) if shape else (3,)
    ours = group.create_array("ours", shape=data.shape, chunks=chunks, dtype=dtype, compressors=compressors)
    theirs = group.create_array("theirs", shape=data.shape, chunks=chunks, dtype=dtype, compressors=compressors)
    theirs[:] = data
    for key, raw in ChunkEncoder(ours).items(data, 0):
        (tmp_path / "g" / key).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / "g" / key).write_bytes(raw)
        assert raw == (tmp_path / "g" / key.replace("ours/", "theirs/", 1)).read_bytes()
    np.testing.assert_array_equal(zarr.open_array(tmp_path / "g" / "ours")[:], data)


def test_frames_of_two_byte_samples_use_blosc_bitshuffle_and_bytes_use_zstd():
    assert frame_compressors("uint16")[0].to_dict()["configuration"]["shuffle"] == "bitshuffle"
    assert frame_compressors("uint8")[0].to_dict()["name"] == "zstd"
