"""Names of everything inside a session folder (a Zarr v3 group).

    <session>/                 root group; attributes follow schemas/session.schema.json
      <sensor>/                one group per sensor ("radar", "lidar")
        frames                 (N, *shape) raw frames, the device's dtype
        stamps_ns              (N,) int64 host time.monotonic_ns() at arrival
        counter                (N,) int64 device frame counter

All three arrays of a sensor share one chunk length of about one second of
frames, so chunk i of each describes the same frames and a whole chunk is the
unit that a crash can lose.
"""

from __future__ import annotations

import math

from saeda_collect.records.session import SCHEMA_ID, STATUS_COMPLETE, STATUS_RECORDING, STATUS_REPAIRED

__all__ = ["SCHEMA_ID", "STATUS_COMPLETE", "STATUS_RECORDING", "STATUS_REPAIRED", "FRAMES", "STAMPS", "COUNTER", "ARRAYS", "chunk_length"]
FRAMES = "frames"
STAMPS = "stamps_ns"
COUNTER = "counter"
ARRAYS = (FRAMES, STAMPS, COUNTER)


def chunk_length(fps: float) -> int:
    """Frames per chunk: one second at the nominal rate, at least one frame."""
    return max(1, math.ceil(fps))
