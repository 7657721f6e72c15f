"""Session groups inside a dataset: their attributes, windows and splits.

A session group's attributes hold the session's own attributes (as captured),
its content and chunk hashes, its windows as index ranges, its labels with
their history, and the split of each window.
"""

from __future__ import annotations

from typing import Any

import zarr

from saeda_collect.dataset import layout
from saeda_collect.dataset.repo import SplitParams, read_attrs, write_attrs
from saeda_collect.dataset.splits import SplitInput, assign_splits
from saeda_collect.validation import schema_version
from saeda_collect.windows import Window


def window_records(windows: list[Window]) -> list[dict[str, Any]]:
    return [w.to_dict() for w in windows]


def windows_from_records(records: list[dict[str, Any]]) -> list[Window]:
    return [Window.from_dict(r) for r in records]


def new_session_doc(
    session_attrs: dict[str, Any], content_hash: str, hashes: dict[str, list[str]], windows: list[Window], labels: dict[str, Any]
) -> dict[str, Any]:
    return {
        "schema": layout.SESSION_SCHEMA_ID,
        "schema_version": schema_version(layout.SCHEMA_NAME),
        "session": session_attrs,
        "content_hash": content_hash,
        "chunk_hashes": hashes,
        "windows": window_records(windows),
        "labels": labels,
        "splits": [],
    }


def read_session_doc(root: zarr.Group, session_id: str) -> dict[str, Any]:
    return read_attrs(root[layout.session_group(session_id)], f"dataset session {session_id}")


def write_session_doc(root: zarr.Group, session_id: str, doc: dict[str, Any]) -> None:
    write_attrs(root[layout.session_group(session_id)], doc, f"dataset session {session_id}")


def resplit(root: zarr.Group, doc: dict[str, Any], session_docs: dict[str, dict[str, Any]]) -> None:
    """Recompute every session's splits; write the session docs that changed; update `doc`.

    `session_docs` must hold every session of the dataset (id -> its attributes).
    """
    params = SplitParams(**doc["split_params"])
    items = [SplitInput(sid, d["labels"]["default"], windows_from_records(d["windows"])) for sid, d in session_docs.items()]
    splits, summary = assign_splits(items, params)
    for sid, session_doc in session_docs.items():
        if session_doc["splits"] != splits[sid]:
            session_doc["splits"] = splits[sid]
            write_session_doc(root, sid, session_doc)
    doc["splits"] = summary
