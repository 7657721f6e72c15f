"""Names of everything inside a dataset repository (a Zarr v3 hierarchy in Icechunk).

    /                              root group; attributes follow schemas/dataset.schema.json
      sessions/<session_id>/       one group per session; attributes: the session's own
                                   attributes, its content hash and chunk hashes, its
                                   windows (index ranges), labels with history, splits
        <sensor>/frames            the session's arrays, copied once, same chunks
        <sensor>/stamps_ns
        <sensor>/counter

A version is an Icechunk tag on a commit of branch `main`; `release` in the root
attributes names it. The same hierarchy is what a pack (.zarr.zip) holds.
"""

from __future__ import annotations

from saeda_collect.session.semantics import HPS3D_INVALID_MIN

SCHEMA_ID = "saeda.dataset"
SESSION_SCHEMA_ID = "saeda.dataset.session"
SCHEMA_NAME = "dataset"
BRANCH = "main"
SESSIONS = "sessions"
SPLITS = ("train", "val", "test")
DROPPED = "dropped"  # a window straddling a block boundary between two splits
VERSION_PATTERN = r"^[0-9]+\.[0-9]+\.[0-9]+$"
PACK_SUFFIX = ".zarr.zip"
# HPS-3D codes at or above this value mark invalid pixels. Kept importable for saeda_model.data
# until it reads `saeda_collect.session.semantics.sensor_semantics`, which is what saeda_collect uses.
LIDAR_INVALID_MIN = HPS3D_INVALID_MIN


def session_group(session_id: str) -> str:
    return f"{SESSIONS}/{session_id}"


def array_key(sensor: str, name: str) -> str:
    """Key of a session array relative to its session group, as used in chunk hashes."""
    return f"{sensor}/{name}"
