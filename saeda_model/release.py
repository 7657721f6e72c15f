"""The dataset versions a run may train or be scored on: a released tag or a pack.

Main's head moves with every `dataset add` (which redraws the splits) and `label set`,
so a run trained on it could never be scored again on the data it names, and no command
can name a head's snapshot. `train`, `sweep` and `evaluate --dataset` refuse it, naming
the tag to make (docs/decisions.md, 2026-12-18).
"""

from __future__ import annotations

from saeda_collect.dataset.reader import DatasetVersion, open_version
from saeda_collect.errors import ConfigError


def open_release(target: str) -> DatasetVersion:
    """The version `target` names; ConfigError for main's head (a pack's content is fixed by its sha256)."""
    version = open_version(target)
    if version.version is None and version.snapshot_id is not None:
        raise ConfigError(
            f"{target}: main's head, not a released version (every add and label set changes it, so a run on it could not "
            f"be scored again); release it with `saeda dataset tag {target} VERSION --message TEXT` and use {target}@VERSION"
        )
    return version
