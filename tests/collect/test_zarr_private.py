"""The contract saeda relies on from zarr-python's private API (saeda_collect/zarr_private.py).

Each test names one private piece; a zarr release that changes it fails here.
"""

from __future__ import annotations

import numpy as np
import pytest
import zarr
from zarr.codecs import BloscCodec, ZstdCodec

from saeda_collect.bounded_codecs import BoundedCodecPipeline, use_bounded_codecs
from saeda_collect.zarr_private import DECODE_HOOK, CodecPipeline, adopt_shape, buffer_prototype, compressor_encoder, shape_documents, sync


def test_sync_runs_a_coroutine_on_zarrs_loop():
    async def answer() -> int:
        return 42

    assert sync(answer()) == 42


def test_buffer_prototype_wraps_and_returns_bytes():
    assert buffer_prototype().buffer.from_bytes(b"chunk").to_bytes() == b"chunk"


@pytest.mark.parametrize("codec", [ZstdCodec(level=3), BloscCodec(cname="zstd", clevel=1, shuffle="bitshuffle")])
def test_the_inner_compressor_encodes_chunks_that_zarr_decodes(codec):
    store = zarr.storage.MemoryStore()
    array = zarr.create_array(store, shape=(4, 8), chunks=(2, 8), dtype="uint16", compressors=(codec,))
    data = np.arange(32, dtype="<u2").reshape(4, 8)
    encode = compressor_encoder(codec)
    for i in range(2):
        raw = encode(np.ascontiguousarray(data[2 * i : 2 * i + 2]).reshape(-1).view(np.uint8))
        key = array.metadata.encode_chunk_key((i, 0))
        sync(store.set(key, buffer_prototype().buffer.from_bytes(bytes(raw))))
    np.testing.assert_array_equal(array[:], data)
    assert compressor_encoder(zarr.codecs.Crc32cCodec()) is None


@pytest.mark.parametrize("codec_class", [ZstdCodec, BloscCodec])
def test_zarr_decodes_every_chunk_through_the_hook_bounded_codecs_override(codec_class, monkeypatch):
    calls = []
    original = getattr(codec_class, DECODE_HOOK)

    def counted(self, *args, **kwargs):
        calls.append(type(self).__name__)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(codec_class, DECODE_HOOK, counted)
    use_bounded_codecs()
    store = zarr.storage.MemoryStore()
    zarr.create_array(store, shape=(6,), chunks=(2,), dtype="uint8", compressors=(codec_class(),))[:] = np.arange(6, dtype="uint8")
    array = zarr.open_array(store, mode="r")  # read as any stored array is: codecs from the registry
    assert list(array[:]) == list(range(6)) and len(calls) == 3  # one per chunk, through saeda's bounded subclass
    assert all(name.startswith("Bounded") for name in calls)


def test_zarr_builds_every_arrays_pipeline_from_its_codecs_with_the_configured_class(monkeypatch):
    built = []
    original = CodecPipeline.from_codecs.__func__

    def counted(cls, codecs, **kwargs):
        built.append(cls)
        return original(cls, codecs, **kwargs)

    monkeypatch.setattr(CodecPipeline, "from_codecs", classmethod(counted))
    use_bounded_codecs()
    store = zarr.storage.MemoryStore()
    zarr.create_array(store, shape=(4,), chunks=(2,), dtype="uint8")
    zarr.open_array(store, mode="r")
    assert built == [BoundedCodecPipeline, BoundedCodecPipeline]  # once for the created array, once for the opened one


@pytest.mark.parametrize("shape", [(6, 3), (0, 3), (4, 3)])
def test_the_documents_of_another_shape_are_what_resize_stores(tmp_path, shape):
    def create(name: str) -> zarr.Array:
        return zarr.create_array(
            tmp_path / name,
            shape=(2, 3),
            chunks=(2, 3),
            dtype="uint16",
            filters=(zarr.codecs.TransposeCodec(order=(1, 0)),),
            compressors=(ZstdCodec(level=2), zarr.codecs.Crc32cCodec()),
            attributes={"note": "x"},
        )

    ours, theirs = create("ours"), create("theirs")
    documents = shape_documents(ours)
    for _ in range(2):  # the function can be called again: one document per call
        stored = documents(shape)
    assert ours.shape == (2, 3)  # nothing changed yet
    theirs.resize(shape)
    assert stored == {"zarr.json": (tmp_path / "theirs" / "zarr.json").read_bytes()}
    (tmp_path / "ours" / "zarr.json").write_bytes(stored["zarr.json"])
    adopt_shape(ours, shape)
    assert ours.shape == shape
    ours[:] = np.arange(shape[0] * 3, dtype="uint16").reshape(shape)  # zarr writes within the adopted shape
    np.testing.assert_array_equal(zarr.open_array(tmp_path / "ours", mode="r")[:], np.arange(shape[0] * 3).reshape(shape))


def test_the_tasks_left_on_zarrs_loop_are_cancelled_and_awaited():
    import asyncio

    from saeda_collect.zarr_private import cancel_pending_tasks

    async def start_one() -> asyncio.Task:
        return asyncio.ensure_future(asyncio.sleep(60))  # as a failed read's sibling chunks are left

    left = sync(start_one())
    cancel_pending_tasks()
    assert left.cancelled()
