"""What a TARGET names, decided in one place for every command that takes one.

A session folder (it holds `zarr.json`), a pack (`*.zarr.zip`), a released version
(`PATH@TAG`), or a dataset repository (a folder: main's head). Opening the thing is
each caller's business (a session, a dataset version, labels); naming it is here, so
`label`, `review`, `dataset` and `train` read a TARGET alike.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from saeda_collect.errors import SaedaError

PACK_SUFFIX = ".zarr.zip"
SESSION, DATASET, VERSION, PACK = "session folder", "dataset", "released version", "pack"


@dataclass(frozen=True)
class Target:
    text: str  # as the user gave it
    kind: str  # SESSION, DATASET, VERSION or PACK
    path: Path  # the folder or file (for VERSION: the dataset folder)
    version: str | None = None  # the tag of a VERSION

    @property
    def released(self) -> bool:
        """A tag or a pack: read only, never rewritten."""
        return self.kind in (VERSION, PACK)


def resolve(text: str | Path, *, error: type[SaedaError] = SaedaError) -> Target:
    """The Target `text` names; `error` (one line) where it names nothing."""
    text = str(text)
    path = Path(text)
    if (path / "zarr.json").is_file():
        return Target(text, SESSION, path)
    if text.endswith(PACK_SUFFIX):
        return Target(text, PACK, path)
    repo, at, tag = text.rpartition("@")
    if at and tag and "/" not in tag:
        return Target(text, VERSION, Path(repo), tag)
    if path.is_dir():
        return Target(text, DATASET, path)
    raise error(f"{text}: no such session folder, dataset (PATH or PATH@VERSION) or pack (*{PACK_SUFFIX})")
