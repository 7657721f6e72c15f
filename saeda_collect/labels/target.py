"""Open what an annotator names: a session folder or a dataset repository."""

from __future__ import annotations

from pathlib import Path

from saeda_collect.errors import LabelError
from saeda_collect.labels.model import LabelTarget
from saeda_collect.labels.session_store import SessionLabels


def open_label_target(target: str) -> LabelTarget:
    """A session folder -> SessionLabels; a dataset repository -> DatasetLabels (its branch).

    "PATH@TAG" is refused: a released tag is never rewritten.
    """
    path = Path(target)
    repo, at, tag = target.rpartition("@")
    if not path.exists() and at and "/" not in tag:
        raise LabelError(
            f"{target}: labels of released tag {tag!r} are never rewritten; label the branch ({repo}), then tag a new version"
        )
    if not path.is_dir():
        raise LabelError(f"{target}: no such session folder or dataset repository")
    if (path / "zarr.json").is_file():
        return SessionLabels(path)
    try:  # the dataset side is optional here; import it only when a dataset is named
        from saeda_collect.dataset.labels import DatasetLabels
    except ImportError as err:
        raise LabelError(f"{target}: not a session folder, and dataset labels are unavailable ({err})") from None
    return DatasetLabels(path)
