"""What changed between two versions: sessions, label changes, windows per class and split."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import pandas as pd

from saeda_collect.dataset.reader import DatasetVersion
from saeda_collect.labels import LabelChange


@dataclass(frozen=True)
class VersionDiff:
    added: list[str]
    removed: list[str]
    label_changes: list[LabelChange]  # in the newer version's history, not in the older's
    windows_before: pd.DataFrame  # windows per class (rows) and split (columns)
    windows_after: pd.DataFrame


def windows_per_class(version: DatasetVersion) -> pd.DataFrame:
    """Counts of labelled windows in a split, per label (rows) and split (columns)."""
    return _per_class(version.window_table())


def _per_class(table: pd.DataFrame) -> pd.DataFrame:
    counts = pd.crosstab(table["label"], table["split"]) if len(table) else pd.DataFrame()
    return counts.reindex(columns=[c for c in ("train", "val", "test") if c in counts.columns])


def diff_versions(a: DatasetVersion, b: DatasetVersion) -> VersionDiff:
    old, new = set(a.sessions()), set(b.sessions())
    changes: list[LabelChange] = []
    for sid in sorted(new):
        before = len(a.labels(sid).history) if sid in old else 0
        changes += b.labels(sid).history[before:]
    return VersionDiff(sorted(new - old), sorted(old - new), changes, windows_per_class(a), windows_per_class(b))


def describe(version: DatasetVersion) -> dict[str, Any]:
    """What `saeda dataset info` shows: sessions (label None: captured unlabelled), windows per
    class and split, the unlabelled (pairs-only) windows, splits, stats."""
    record = version.record
    sessions = {
        sid: {"label": e.label, "windows": e.n_windows, "content_hash": e.content_hash} for sid, e in sorted(record.sessions.items())
    }
    table = version.window_table(include_unlabelled=True)
    labelled = table["labelled"].astype(bool)
    return {
        "task": version.task.name,
        "version": version.version,
        "release": None if record.release is None else record.release.to_json(),
        "sessions": sessions,
        "windows_per_class": _per_class(table[labelled]).to_dict(orient="index"),
        "unlabelled_windows": int((~labelled).sum()),  # train-split pairs only
        "mixed_windows": int(table["mixed"].sum()),  # of those, across a change of label
        "label_policy": version.label_policy,
        "splits": record.splits.to_json(),
        "window_params": record.window_params.to_dict(),
        "stats": {modality: stats.to_json() for modality, stats in record.stats.items()},
    }
