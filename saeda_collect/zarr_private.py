"""Every use of zarr-python's private API, in one place.

zarr 3 keeps its event loop, its buffers and its codecs' inner compressors private.
The session writer (whole chunks encoded by hand, stored in one loop call), the dataset
copy and the pack (stored bytes moved without decoding) need them for speed, and the
bounded codecs override the per-chunk decode hook. `tests/test_zarr_private.py` checks
each against the installed zarr, so a zarr release that changes one fails there, naming
it, instead of a writer producing chunks that zarr cannot read.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from zarr.codecs import BloscCodec, ZstdCodec
from zarr.core.buffer import default_buffer_prototype as buffer_prototype
from zarr.core.sync import sync

__all__ = ["DECODE_HOOK", "buffer_prototype", "compressor_encoder", "sync"]

# The method zarr calls to decode one chunk with a bytes-to-bytes codec (bounded_codecs overrides it).
DECODE_HOOK = "_decode_sync"


def compressor_encoder(codec: Any) -> Callable[[Any], Any] | None:
    """The encode function of the numcodecs compressor inside zarr's zstd or blosc codec
    (None for any other codec)."""
    if isinstance(codec, ZstdCodec):
        return codec._zstd_codec.encode
    if isinstance(codec, BloscCodec):
        return codec._blosc_codec.encode
    return None
