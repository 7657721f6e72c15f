"""Export one version to HDF5 (h5py), for Keras or MATLAB users, and import it back.

    /                                  attribute "saeda_dataset": the root attributes as JSON
      sessions/<session_id>/           attribute "saeda_dataset_session": the session group's as JSON
        <sensor>/frames, stamps_ns, counter    the arrays, chunked as in the dataset, gzip
        windows/id, start_s, end_s, low_quality, label, split, <sensor>_start, <sensor>_stop
                                       the window table as plain columns (for MATLAB; label "" where a
                                       window has none); the JSON is what `import` reads back

Import writes a new dataset repository in one commit, checks every chunk against
the hashes written with the version, and tags it with the version it was
exported from.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import zarr
from rich.progress import Progress

from saeda_collect.dataset import integrity, layout
from saeda_collect.dataset.reader import DatasetVersion, open_version
from saeda_collect.dataset.repo import create_repository, read_attrs, write_attrs
from saeda_collect.errors import DatasetError
from saeda_collect.session import layout as session_layout
from saeda_collect.validation import validate
from saeda_collect.outputs import written_whole

ROOT_ATTR = "saeda_dataset"
SESSION_ATTR = "saeda_dataset_session"


def _write_windows(group: h5py.Group, version: DatasetVersion, session_id: str) -> None:
    doc = version.session_doc(session_id)
    state = version.labels(session_id)
    windows = group.create_group("windows")
    records = doc["windows"]
    windows["id"] = np.array([r["id"] for r in records], dtype=np.int64)
    windows["start_s"] = np.array([r["start_s"] for r in records], dtype=np.float64)
    windows["end_s"] = np.array([r["end_s"] for r in records], dtype=np.float64)
    windows["low_quality"] = np.array([r["low_quality"] for r in records], dtype=bool)
    windows["label"] = np.array([(state.label(r["id"]) or "").encode() for r in records], dtype="S")
    windows["split"] = np.array([s.encode() for s in doc["splits"]], dtype="S")
    for sensor in sorted(records[0]["spans"]) if records else []:
        windows[f"{sensor}_start"] = np.array([r["spans"][sensor]["start"] for r in records], dtype=np.int64)
        windows[f"{sensor}_stop"] = np.array([r["spans"][sensor]["stop"] for r in records], dtype=np.int64)


def export_hdf5(target: str, out: str | Path, *, show_progress: bool = False) -> Path:
    """Write the version `target` to the HDF5 file `out` (which must not exist)."""
    out = Path(out)
    if out.exists():
        raise DatasetError(f"{out}: already exists; remove it or choose another name")
    version = open_version(target)
    with written_whole(out) as tmp, h5py.File(tmp, "w") as f, Progress(disable=not show_progress, transient=True) as progress:
        f.attrs[ROOT_ATTR] = json.dumps(version.attrs)
        bar = progress.add_task("exporting", total=len(version.sessions()))
        for sid in version.sessions():
            doc = version.session_doc(sid)
            group = f.create_group(layout.session_group(sid))
            group.attrs[SESSION_ATTR] = json.dumps(doc)
            for sensor in sorted(doc["session"]["sensors"]):
                for name in session_layout.ARRAYS:
                    array = version.array(sid, sensor, name)
                    data = group.create_dataset(f"{sensor}/{name}", shape=array.shape, dtype=array.dtype,
                                                chunks=array.chunks if array.shape[0] else None, compression="gzip", compression_opts=1)
                    for start, rows in integrity.batches(array):
                        data[start : start + len(rows)] = rows
            _write_windows(group, version, sid)
            progress.advance(bar)
    return out


def _import_session(f: h5py.File, root: zarr.Group, sid: str) -> None:
    source = f[layout.session_group(sid)]
    doc = json.loads(source.attrs[SESSION_ATTR])
    validate(doc, layout.SCHEMA_NAME, f"{f.filename} session {sid}")
    group = root.create_group(layout.session_group(sid))
    for key, expected in sorted(doc["chunk_hashes"].items()):
        data = source[key]
        chunk_len = data.chunks[0] if data.chunks else max(1, data.shape[0])
        sensor, name = key.split("/")
        if sensor not in group:  # the sensor group's attributes, as a session folder has them
            group.create_group(sensor, attributes={"info": doc["session"]["sensors"][sensor]})
        target = group[sensor].create_array(name, shape=data.shape, chunks=(chunk_len, *data.shape[1:]), dtype=data.dtype)
        step = chunk_len * integrity.BATCH_CHUNKS
        found: list[str] = []
        for start in range(0, data.shape[0], step):
            rows = data[start : start + step]
            target[start : start + len(rows)] = rows
            found += integrity.chunk_hashes(rows, chunk_len)
        if found != expected:
            bad = next((i for i, (a, b) in enumerate(zip(found, expected)) if a != b), min(len(found), len(expected)))
            raise DatasetError(f"{f.filename}: {key} of session {sid} chunk {bad} does not match its stored sha256; the file is damaged")
    write_attrs(group, doc, f"{f.filename} session {sid}")


def import_hdf5(source: str | Path, path: str | Path, *, show_progress: bool = False) -> str | None:
    """Create the dataset `path` from an exported HDF5 file; returns the version tagged (if any)."""
    source = Path(source)
    if not source.is_file():
        raise DatasetError(f"{source}: no such HDF5 file")
    with h5py.File(source, "r") as f:
        if ROOT_ATTR not in f.attrs:
            raise DatasetError(f"{source}: not a saeda dataset export (no {ROOT_ATTR!r} attribute at /)")
        doc = json.loads(f.attrs[ROOT_ATTR])
        repo = create_repository(path)
        session = repo.writable_session(layout.BRANCH)
        root = zarr.open_group(session.store, mode="w")
        write_attrs(root, doc, str(source))
        read_attrs(root, str(source))  # refuses a newer major schema version
        root.create_group(layout.SESSIONS)
        with Progress(disable=not show_progress, transient=True) as progress:
            bar = progress.add_task("importing", total=len(doc["sessions"]))
            for sid in sorted(doc["sessions"]):
                _import_session(f, root, sid)
                progress.advance(bar)
    release = doc["release"]
    snapshot = session.commit(f"import {source.name}")
    if release:
        repo.create_tag(release["version"], snapshot)
    return release["version"] if release else None
