"""Open what an annotator names: a session folder or a dataset repository."""

from __future__ import annotations

from pathlib import Path

from saeda_collect.errors import LabelError
from saeda_collect.labels.model import LabelTarget
from saeda_collect.labels.session_store import SessionLabels


def open_label_target(target: str, *, read_only: bool = False) -> LabelTarget:
    """A session folder -> SessionLabels; a dataset repository -> DatasetLabels (its branch).

    "PATH@TAG" and packs are refused for writing (a released tag is never rewritten);
    with `read_only` (label show) they open as VersionLabels.
    """
    path = Path(target)
    if path.is_dir() and (path / "zarr.json").is_file():
        return SessionLabels(path)
    from saeda_collect.dataset import layout, open_version  # a dataset named: the dataset side (it imports labels)
    from saeda_collect.dataset.labels import DatasetLabels, VersionLabels

    if path.is_dir():
        return DatasetLabels(path)
    repo, at, tag = target.rpartition("@")
    released = (at and "/" not in tag) or target.endswith(layout.PACK_SUFFIX)
    if released and read_only:
        return VersionLabels(open_version(target))
    if released:
        raise LabelError(f"{target}: labels of a released version are never rewritten; label the branch ({repo or target}), then tag a new version")
    raise LabelError(f"{target}: no such session folder or dataset repository")
