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

from saeda_collect.records.dataset import SCHEMA_ID, SCHEMA_NAME, SESSION_SCHEMA_ID
from saeda_collect.validation import check_session_id

__all__ = [
    "SCHEMA_ID",
    "SCHEMA_NAME",
    "SESSION_SCHEMA_ID",
    "BRANCH",
    "SESSIONS",
    "SPLITS",
    "DROPPED",
    "VERSION_PATTERN",
    "session_group",
    "array_key",
]
BRANCH = "main"
SESSIONS = "sessions"
SPLITS = ("train", "val", "test")
DROPPED = "dropped"  # a window straddling a block boundary between two splits
VERSION_PATTERN = r"[0-9]+\.[0-9]+\.[0-9]+\Z"  # with re.match: \Z, as $ matches before a newline


def session_group(session_id: str) -> str:
    """The group of a session; an id that is not a plain name (`..`, `a/b`) is refused, never made a path."""
    return f"{SESSIONS}/{check_session_id(session_id)}"


def array_key(sensor: str, name: str) -> str:
    """Key of a session array relative to its session group, as used in chunk hashes."""
    return f"{sensor}/{name}"
