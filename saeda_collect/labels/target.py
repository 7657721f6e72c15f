"""Open what an annotator names: a session folder, a dataset repository, or (to read) a version or pack."""

from __future__ import annotations

from saeda_collect.errors import LabelError
from saeda_collect.labels.model import LabelTarget
from saeda_collect.labels.session_store import SessionLabels
from saeda_collect.targets import SESSION, resolve


def open_label_target(target: str, *, read_only: bool = False) -> LabelTarget:
    """A session folder -> SessionLabels; a dataset repository -> DatasetLabels (its branch).

    A released version (PATH@TAG) or a pack is refused for writing (a released tag is
    never rewritten); with `read_only` (label show) it opens as VersionLabels.
    """
    named = resolve(target, error=LabelError)
    if named.kind == SESSION:
        return SessionLabels(named.path)
    from saeda_collect.dataset import open_version  # a dataset named: the dataset side (it imports labels)
    from saeda_collect.dataset.labels import DatasetLabels, VersionLabels

    if not named.released:
        return DatasetLabels(named.where)
    if read_only:
        return VersionLabels(open_version(target))
    raise LabelError(f"{target}: labels of a released version are never rewritten; label the branch ({named.where}), then tag a new version")
