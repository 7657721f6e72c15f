"""Session groups inside a dataset: their attributes, windows and splits.

A session group's attributes hold the session's own attributes (as captured),
its content and chunk hashes, its windows as index ranges, its labels with
their history, and the split of each window.
"""

from __future__ import annotations

import copy
from dataclasses import replace

import zarr

from saeda_collect.dataset import layout
from saeda_collect.dataset.repo import SplitParams, write_document
from saeda_collect.dataset.splits import SplitInput, assign_splits
from saeda_collect.labels import LabelState
from saeda_collect.records.dataset import DatasetRecord, SessionGroup, SplitSummary
from saeda_collect.session.nodes import group_at


def read_session_group(root: zarr.Group, session_id: str, source: str = "dataset") -> SessionGroup:
    group = group_at(root, layout.session_group(session_id))
    return SessionGroup.from_json(copy.deepcopy(dict(group.attrs)), f"{source} session {session_id}")


def write_session_group(root: zarr.Group, session_id: str, group: SessionGroup) -> None:
    write_document(group_at(root, layout.session_group(session_id)), group.to_json(), f"dataset session {session_id}")


def resplit(root: zarr.Group, record: DatasetRecord, groups: dict[str, SessionGroup]) -> DatasetRecord:
    """Recompute every session's splits; write (and replace in `groups`) the session groups
    whose splits changed; returns `record` with the new split summary.

    `groups` must hold every session of the dataset.
    """
    params = SplitParams(**record.split_params)
    items = [
        SplitInput(sid, LabelState.from_dict(dict(g.labels), f"dataset session {sid} labels").default, list(g.windows))
        for sid, g in groups.items()
    ]
    splits, summary = assign_splits(items, params)
    for sid, group in list(groups.items()):
        if group.splits != tuple(splits[sid]):
            groups[sid] = replace(group, splits=tuple(splits[sid]))
            write_session_group(root, sid, groups[sid])
    return replace(record, splits=SplitSummary.from_json(summary))
