"""Release a version (a tag, never rewritten) and list the released ones.

Tagging first commits the train-split statistics and the release note onto
`main` (one commit), then tags that commit. Statistics are recomputed only
when the sessions or the splits changed since they were last computed.
"""

from __future__ import annotations

import hashlib
import json
import reprlib
from dataclasses import dataclass, replace
from pathlib import Path

import icechunk
import zarr

from saeda_collect.dataset import layout
from saeda_collect.dataset.repo import Draft, check_version_name, commit_change, now_iso, open_repository, read_dataset, write_dataset
from saeda_collect.dataset.sessions import read_session_group
from saeda_collect.dataset.stats import train_stats
from saeda_collect.dataset.storage import location
from saeda_collect.errors import DatasetError
from saeda_collect.progress import SILENT, Progress
from saeda_collect.records.dataset import DatasetRecord, Release, SessionGroup
from saeda_collect.session.nodes import group_at
from saeda_collect.validation import check_text

MAX_TAG_CHARS = 128


@dataclass(frozen=True)
class VersionInfo:
    version: str
    message: str
    at: str
    snapshot: str
    windows: dict[str, int]  # per split
    dropped_windows: int
    n_sessions: int


def _stats_key(groups: dict[str, SessionGroup]) -> str:
    key = {sid: [g.content_hash, list(g.splits)] for sid, g in sorted(groups.items())}
    return hashlib.sha256(json.dumps(key).encode()).hexdigest()


def refresh_stats(root: zarr.Group, record: DatasetRecord, *, progress: Progress = SILENT) -> DatasetRecord:
    """`record` with its stats recomputed over the train split where sessions or splits changed."""
    groups = {sid: read_session_group(root, sid) for sid in record.sessions}
    key = _stats_key(groups)
    if key == record.stats_key:
        return record
    inputs = {sid: (group_at(root, layout.session_group(sid)), g.session, list(g.windows), list(g.splits)) for sid, g in groups.items()}
    return replace(record, stats=train_stats(inputs, progress), stats_key=key)


def tag_version(path: str | Path, version: str, message: str, *, progress: Progress = SILENT) -> str:
    """Release main's head as `version`; returns the tagged snapshot id. An existing tag is refused."""
    _check_tag(path, version, message)
    where = location(path)
    repo = open_repository(where)

    def release(draft: Draft) -> None:
        _check_new_tag(repo, path, version)  # again on every try: another tagger may have won meanwhile
        record = read_dataset(draft.root, str(path))
        if not record.sessions:
            raise DatasetError(f"{path}: the dataset has no sessions; add some with `saeda dataset add` before tagging")
        record = refresh_stats(draft.root, record, progress=progress)
        write_dataset(draft.root, replace(record, release=Release(version=version, message=message, at=now_iso())), str(path))

    with where.writers():  # on a folder, tagging is one turn; on S3, Icechunk refuses a second tag
        _, snapshot = commit_change(where, f"release {version}: {message}", release)
        if snapshot is None:  # a release writes its record, so a commit always follows
            raise DatasetError(f"{path}: releasing {version} changed nothing, so there is no snapshot to tag")
        try:
            repo.create_tag(version, snapshot)
        except icechunk.IcechunkError:
            _check_new_tag(repo, path, version)  # lost the race to another tagger: say so
            raise
    return snapshot


def _check_new_tag(repo: icechunk.Repository, path: str | Path, version: str) -> None:
    if version in repo.list_tags():
        raise DatasetError(f"{path}: version {version} already exists and a released version is never rewritten; tag a new version")


def _check_tag(path: str | Path, version: str, message: str) -> None:
    # A tag is a file name to Icechunk and a number to `list`: bound it before either sees it.
    if len(version) > MAX_TAG_CHARS:
        raise DatasetError(f"{path}: version {reprlib.repr(version)} is {len(version)} characters long; at most {MAX_TAG_CHARS}")
    check_version_name(version)
    check_text(message, "message", str(path), error=DatasetError)


def _version_key(version: str) -> tuple[int, ...]:
    return tuple(int(x) for x in version.split(".")) if all(x.isdigit() for x in version.split(".")) else (0,)


def list_versions(path: str | Path) -> list[VersionInfo]:
    """Every tag, oldest version number first, with its release note and window counts."""
    repo = open_repository(path)
    out = []
    for tag in sorted(repo.list_tags(), key=_version_key):
        root = zarr.open_group(repo.readonly_session(tag=tag).store, mode="r")
        record = read_dataset(root, f"{path}@{tag}")
        release = record.release or Release(version=tag, message="", at="")
        out.append(
            VersionInfo(
                tag,
                release.message,
                release.at,
                repo.lookup_tag(tag),
                dict(record.splits.windows),
                record.splits.dropped_windows,
                len(record.sessions),
            )
        )
    return out
