"""Every use of zarr-python's private API, in one place.

zarr 3 keeps its event loop, its buffers, its codecs' inner compressors and its
metadata documents private. The session writer (whole chunks encoded by hand, shapes
stored without a hop through the event loop), the dataset copy and the pack (stored
bytes moved without decoding) need them for speed, and the bounded codecs override the
per-chunk decode hook and zarr's codec pipeline, and a command ends by closing what zarr left
on its loop. `tests/collect/test_zarr_private.py` checks each against the installed
zarr, so a zarr release that changes one fails there, naming it, instead of a writer
producing chunks or metadata that zarr cannot read.
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import Callable
from typing import Any

import zarr
from zarr.codecs import BloscCodec, ZstdCodec
from zarr.core import sync as zarr_sync
from zarr.core.buffer import default_buffer_prototype as buffer_prototype
from zarr.core.buffer.cpu import as_numpy_array_wrapper
from zarr.core.codec_pipeline import BatchedCodecPipeline as CodecPipeline
from zarr.core.sync import sync

__all__ = [
    "DECODE_HOOK",
    "CodecPipeline",
    "adopt_shape",
    "as_numpy_array_wrapper",
    "buffer_prototype",
    "cancel_pending_tasks",
    "compressor_encoder",
    "shape_documents",
    "sync",
]

# The method zarr calls to decode one chunk with a bytes-to-bytes codec (bounded_codecs overrides it).
# CodecPipeline: zarr's default pipeline, whose `from_codecs` builds every array's (bounded_codecs
# subclasses it); as_numpy_array_wrapper: how zarr's own codecs run a bytes -> bytes function.
DECODE_HOOK = "_decode_sync"


def compressor_encoder(codec: Any) -> Callable[[Any], Any] | None:
    """The encode function of the numcodecs compressor inside zarr's zstd or blosc codec
    (None for any other codec)."""
    if isinstance(codec, ZstdCodec):
        return codec._zstd_codec.encode
    if isinstance(codec, BloscCodec):
        return codec._blosc_codec.encode
    return None


def shape_documents(array: Any) -> Callable[[tuple[int, ...]], dict[str, bytes]]:
    """A function giving the metadata documents zarr's `resize` would store for `array` with
    another shape (file name under the array -> bytes); nothing is written. The document is
    serialised once and only its shape replaced after: zarr's own serialisation walks every
    codec again each time, several times the cost of the replaced shape."""
    ((name, value),) = array.metadata.to_buffer_dict(buffer_prototype()).items()
    document = json.loads(value.to_bytes())
    indent = zarr.config.get("json_indent")

    def documents(shape: tuple[int, ...]) -> dict[str, bytes]:
        document["shape"] = list(shape)
        return {name: json.dumps(document, allow_nan=True, indent=indent).encode()}

    return documents


def adopt_shape(array: Any, shape: tuple[int, ...]) -> None:
    """Give `array` the shape its stored metadata now has, as zarr's `resize` does once it stored it."""
    object.__setattr__(array.async_array, "metadata", array.metadata.update_shape(shape))


def cancel_pending_tasks(timeout_s: float = 5.0) -> None:
    """Cancel, and wait for, the tasks still pending on zarr's event loop. A read that fails
    on one chunk (a checksum mismatch) returns while the other chunks' reads go on
    (`asyncio.gather` does not cancel them); zarr's exit-time close would then destroy them
    pending, each printing "Task was destroyed but it is pending!". For a process's end."""
    loop = zarr_sync.loop[0]
    if loop is None or loop.is_closed():
        return

    async def cancel_others() -> None:
        others = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
        for task in others:
            task.cancel()
        await asyncio.gather(*others, return_exceptions=True)

    sync(cancel_others(), timeout=timeout_s)
