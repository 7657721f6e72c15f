"""What a TARGET argument addresses (its `Address`), decided in one place for every command that takes one.

A session folder (it holds `zarr.json`), a pack (`*.zarr.zip`), a released version
(`PATH@TAG`), or a dataset repository (a folder: main's head); a dataset or version
may also live on S3 (`s3://BUCKET/PREFIX[@TAG]`, see dataset/storage.py). Opening the thing is
each caller's business (a session, a dataset version, labels); naming it is here, so
`label`, `review`, `dataset` and `train` read a TARGET alike.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from saeda_collect.errors import SaedaError

PACK_SUFFIX = ".zarr.zip"
S3_SCHEME = "s3://"
SESSION, DATASET, VERSION, PACK = "session folder", "dataset", "released version", "pack"


@dataclass(frozen=True)
class Address:
    text: str  # as the user gave it
    kind: str  # SESSION, DATASET, VERSION or PACK
    where: str  # the folder, file or s3:// prefix (for VERSION: the dataset's)
    version: str | None = None  # the tag of a VERSION

    @property
    def path(self) -> Path:
        """The local folder or file (a session folder, a pack, a dataset on this machine)."""
        return Path(self.where)

    @property
    def released(self) -> bool:
        """A tag or a pack: read only, never rewritten."""
        return self.kind in (VERSION, PACK)


def resolve(text: str | Path, *, error: type[SaedaError] = SaedaError) -> Address:
    """The Address `text` names; `error` (one line) where it names nothing."""
    text = str(text)
    path = Path(text)
    if text.startswith(S3_SCHEME):  # checked when opened: a wrong bucket or prefix is the storage's to say
        repo, at, tag = text.rpartition("@")
        return Address(text, VERSION, repo, tag) if at and tag and "/" not in tag else Address(text, DATASET, text)
    if (path / "zarr.json").is_file():
        return Address(text, SESSION, text)
    if text.endswith(PACK_SUFFIX):
        return Address(text, PACK, text)
    repo, at, tag = text.rpartition("@")
    if at and tag and "/" not in tag:
        return Address(text, VERSION, repo, tag)
    if path.is_dir():
        return Address(text, DATASET, text)
    raise error(f"{text}: no such session folder, dataset (PATH, PATH@VERSION or s3://BUCKET/PREFIX[@VERSION]) or pack (*{PACK_SUFFIX})")
