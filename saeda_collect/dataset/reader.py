"""Read one dataset version: the API trainers and the review use.

    v = open_version("floor-ds@1.0.0")     # or "floor-ds" (main's head) or "floor-1.0.0.zarr.zip"
    table = v.window_table()                # one row per labelled window, with label, target and split
    pairs = v.window_table(include_unlabelled=True)   # also the windows with no label (label None)
    frames = v.window_frames(sid, window)   # {"lidar": (n, 60, 160) uint16, "radar": (m, 61, 96) uint8}

Array handles are cached, and a window reads only its slice of frames. A pack comes
from elsewhere: it is checked when opened (pack.open_pack), and each of its arrays
against the version's chunk hashes when first used.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import zarr

from saeda_collect.addresses import PACK, PACK_SUFFIX, SESSION, Address, resolve
from saeda_collect.dataset import layout
from saeda_collect.dataset.frames_cache import mapped_frames
from saeda_collect.dataset.integrity import verify_array
from saeda_collect.dataset.pack import open_pack
from saeda_collect.dataset.repo import open_root, open_snapshot, read_dataset
from saeda_collect.dataset.sessions import read_session_group
from saeda_collect.errors import DatasetError
from saeda_collect.labels import LabelState
from saeda_collect.labels.mixed import LABEL_POLICY, mixed_windows
from saeda_collect.records.dataset import ModalityStats, SessionGroup, WindowParams
from saeda_collect.session import layout as session_layout
from saeda_collect.session.nodes import array_at
from saeda_collect.session.view import SessionView
from saeda_collect.tasks import Task, get_task
from saeda_collect.windows import Window


def open_root_of(target: str) -> tuple[zarr.Group, str | None]:
    """The root group of a target, and the version it names (None for main's head)."""
    named = _dataset_target(target)
    if named.kind == PACK:
        return open_pack(target)[0], None
    return open_root(named.where, named.version), named.version


def open_version(target: str, *, frames_cache: str | Path | None = None) -> DatasetVersion:
    """ "PATH@1.0.0", "PATH" (main branch head), or a .zarr.zip pack. With `frames_cache`
    (a folder), `window_frames` reads memory-mapped frames decoded once (frames_cache.py)."""
    named = _dataset_target(target)
    cache = None if frames_cache is None else Path(frames_cache)
    if named.kind == PACK:
        root, sha256 = open_pack(target)
        return DatasetVersion(root, str(target), content_key=f"sha256-{sha256}", frames_cache=cache)
    root, snapshot = open_snapshot(named.where, named.version)
    return DatasetVersion(root, str(target), named.version, snapshot, frames_cache=cache)


def _dataset_target(target: str) -> Address:
    named = resolve(target, error=DatasetError)
    if named.kind == SESSION:
        raise DatasetError(f"{target}: a session folder, not a dataset; add it to one with `saeda dataset add DATASET {target}`")
    return named


class DatasetVersion:
    """One version of a dataset, read only."""

    def __init__(
        self,
        root: zarr.Group,
        address: str,
        version: str | None = None,
        snapshot_id: str | None = None,
        *,
        content_key: str | None = None,
        frames_cache: Path | None = None,
    ) -> None:
        self.root, self.address, self.snapshot_id, self.frames_cache = root, address, snapshot_id, frames_cache
        self._content_key = content_key or snapshot_id
        self.record = read_dataset(root, address)
        self.task: Task = get_task(self.record.task)
        release = self.record.release
        self.version: str | None = version or (release.version if release and address.endswith(PACK_SUFFIX) else None)
        self._groups: dict[str, SessionGroup] = {}
        self._arrays: dict[tuple[str, str], zarr.Array[Any]] = {}
        self._mapped: dict[tuple[str, str], np.ndarray] = {}  # (session, sensor) -> frames cache map

    @property
    def content_key(self) -> str:
        """What names this version's content (its Icechunk snapshot id, or the sha256 its
        pack was checked against when opened): anything derived from it can be cached under it."""
        if self._content_key is None:
            raise DatasetError(
                f"{self.address}: opened without its snapshot id; open it with open_version to cache what is derived from it"
            )
        return self._content_key

    def sessions(self) -> list[str]:
        return sorted(self.record.sessions)

    @property
    def stats(self) -> Mapping[str, ModalityStats]:
        """Per modality, over the version's train split."""
        return self.record.stats

    @property
    def window_params(self) -> WindowParams:
        return self.record.window_params

    def session_group(self, session_id: str) -> SessionGroup:
        """A session's group (captured attributes, hashes, windows, labels, splits), read once."""
        if session_id not in self._groups:
            if session_id not in self.record.sessions:
                raise DatasetError(f"{self.address}: no session {session_id!r}; see `saeda dataset info {self.address}`")
            self._groups[session_id] = read_session_group(self.root, session_id, self.address)
        return self._groups[session_id]

    def windows(self, session_id: str) -> list[Window]:
        return list(self.session_group(session_id).windows)

    def labels(self, session_id: str) -> LabelState:
        return LabelState.from_dict(dict(self.session_group(session_id).labels), f"{self.address} session {session_id} labels")

    def splits(self, session_id: str) -> list[str]:
        return list(self.session_group(session_id).splits)

    def array(self, session_id: str, sensor: str, name: str = session_layout.FRAMES) -> zarr.Array[Any]:
        key = (session_id, layout.array_key(sensor, name))
        if key not in self._arrays:
            array = array_at(self.root, f"{layout.session_group(session_id)}/{key[1]}")
            if self.address.endswith(PACK_SUFFIX):
                self._check_hashes(session_id, key[1], array)
            self._arrays[key] = array
        return self._arrays[key]

    def _check_hashes(self, session_id: str, key: str, array: zarr.Array[Any]) -> None:
        """Refuse a pack's array whose data differ from the version's hashes: its .sha256 can be
        rewritten with it, and its chunks decode without complaint."""
        problems = verify_array(array, session_id, key, list(self.session_group(session_id).chunk_hashes[key]))
        if problems:
            raise DatasetError(f"{self.address}: {problems[0]}; the pack does not hold the data of its version")

    def window_frames(self, session_id: str, window: int) -> dict[str, np.ndarray]:
        """The frames of one window per sensor: a slice read (never the whole array), or a
        read-only view of the memory-mapped frames cache."""
        spans = self.session_group(session_id).windows[window].spans
        return {s: np.asarray(self._frames(session_id, s)[span.start : span.stop]) for s, span in spans.items()}

    def _frames(self, session_id: str, sensor: str) -> zarr.Array[Any] | np.ndarray:
        if self.frames_cache is None:
            return self.array(session_id, sensor)
        if (session_id, sensor) not in self._mapped:  # mapped once per version object
            self._mapped[session_id, sensor] = mapped_frames(
                self.frames_cache, self.content_key, session_id, sensor, self.array(session_id, sensor)
            )
        return self._mapped[session_id, sensor]

    def window_table(self, include_low_quality: bool = False, include_unlabelled: bool = False) -> pd.DataFrame:
        """One row per window in a split (dropped windows are left out), sessions in id order.

        Windows with no label (of a session captured --unlabelled, not labelled since) are
        train-split pairs: left out unless `include_unlabelled`, then with label None and
        target NaN. Column `labelled` tells them apart; `mixed` marks those of them across a
        change of label (labels/mixed.py), which no run ever takes as a label or scores.
        """
        rows = []
        for sid in self.sessions():
            group = self.session_group(sid)
            state = self.labels(sid)
            labels = [state.label(window.id) for window in group.windows]
            mixed = mixed_windows(list(group.windows), labels)
            for i, (window, split, label) in enumerate(zip(group.windows, group.splits, labels, strict=True)):
                if split == layout.DROPPED or (window.low_quality and not include_low_quality):
                    continue
                if label is None and not include_unlabelled:
                    continue
                rows.append(self._row(sid, window, split, label, i in mixed))
        return pd.DataFrame(rows, columns=self._columns())

    @property
    def label_policy(self) -> str:
        """How windows across a change of label are kept (labels/mixed.py); versions made
        before it was recorded kept them the same way."""
        return self.record.label_policy or LABEL_POLICY

    def _row(self, sid: str, window: Window, split: str, label: str | None, mixed: bool) -> dict[str, Any]:
        target = self.task.target(label) if self.task.kind == "regression" and label is not None else math.nan
        row = {
            "session_id": sid,
            "window": window.id,
            "start_s": window.start_s,
            "end_s": window.end_s,
            "label": label,
            "target": target,
            "labelled": label is not None,
            "mixed": mixed,
            "split": split,
            "low_quality": window.low_quality,
        }
        for sensor, span in sorted(window.spans.items()):
            row.update({f"{sensor}_start": span.start, f"{sensor}_stop": span.stop, f"{sensor}_coverage": span.coverage})
        return row

    def _columns(self) -> list[str]:
        sensors = sorted({s for entry in self.record.sessions.values() for s in entry.sensors})
        base = ["session_id", "window", "start_s", "end_s", "label", "target", "labelled", "mixed", "split", "low_quality"]
        return base + [f"{s}_{c}" for s in sensors for c in ("start", "stop", "coverage")]

    def session(self, session_id: str) -> DatasetSession:
        return DatasetSession(self, session_id)


class DatasetSession(SessionView):
    """A session inside a dataset version, read as a session folder is (SessionView)."""

    def __init__(self, version: DatasetVersion, session_id: str) -> None:
        self._version = version
        self.record = version.session_group(session_id).session
        self.path = f"{version.address}#{session_id}"

    def array(self, sensor: str, name: str) -> zarr.Array[Any]:
        return self._version.array(self.session_id, sensor, name)
