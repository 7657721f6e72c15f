"""What a run checks of its dataset version before any window is decoded (decoding
takes minutes; a refusal after it wastes them).

- A released tag or a pack: main's head moves with every `dataset add` (which redraws
  the splits) and `label set`, so a run trained on it could never be scored again on the
  data it names, and no command can name a head's snapshot. `train`, `sweep` and
  `evaluate --dataset` refuse it, naming the tag to make (docs/decisions.md, D-09).
- `--protocol rig` needs pairs: unlabelled train windows, or `--hide-sessions K`.
"""

from __future__ import annotations

from typing import Any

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


def rig_needs_pairs(dataset: str) -> str:
    return f"{dataset}: --protocol rig needs unlabelled windows (sessions captured with --unlabelled) or --hide-sessions K"


def check_pairs(version: DatasetVersion, spec: Any) -> None:
    """A rig-protocol RunSpec on a version whose train split holds no unlabelled window, read
    off the window table (the rows WindowDataset decodes), is a ConfigError."""
    if spec.protocol != "rig" or spec.hidden_sessions:
        return
    table = version.window_table(include_unlabelled=True)
    if not (~table["labelled"] & (table["split"] == "train")).any():
        raise ConfigError(rig_needs_pairs(spec.dataset))
