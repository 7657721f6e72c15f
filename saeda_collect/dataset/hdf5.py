"""Export one version to HDF5 (h5py), for Keras or MATLAB users, and import it back.

    /                                  attribute "saeda_dataset": the root attributes as JSON
      sessions/<session_id>/           attribute "saeda_dataset_session": the session group's as JSON
        <sensor>/frames, stamps_ns, counter    the arrays, chunked as in the dataset, gzip
        windows/id, start_s, end_s, low_quality, label, split, <sensor>_start, <sensor>_stop
                                       the window table as plain columns (for MATLAB; label "" where a
                                       window has none); the JSON is what `import` reads back

Import writes a new dataset repository in one commit, checks every chunk against
the hashes written with the version, and tags it with the version it was
exported from. The file comes from elsewhere: import reads only objects reached
through hard links (no external or soft link, no external or virtual storage),
checks every array's dtype, shape and chunks against its session's records and its
filters against export's (deflate or none) before reading it, inflates each chunk itself,
stopping at the chunk's size, and builds the repository under a hidden name, renamed when complete,
so a refused file leaves nothing behind.
"""

from __future__ import annotations

import contextlib
import json
import math
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import zarr

from saeda_collect.bounded_codecs import inflate_within
from saeda_collect.dataset import integrity, layout
from saeda_collect.dataset.reader import DatasetVersion, open_version
from saeda_collect.dataset.repo import create_repository, write_dataset, write_document
from saeda_collect.dataset.storage import location
from saeda_collect.errors import DatasetError
from saeda_collect.outputs import check_free_space, written_whole
from saeda_collect.progress import SILENT, Progress
from saeda_collect.records.dataset import DatasetRecord, SessionGroup
from saeda_collect.session import layout as session_layout
from saeda_collect.session.nodes import group_at

ROOT_ATTR = "saeda_dataset"
EXPORT_FILTERS = ((), (h5py.h5z.FILTER_DEFLATE,))  # what export writes (gzip level 1), or no filter at all
ZLIB_WBITS = 15  # HDF5's deflate filter writes zlib streams
# HDF5's own bytes in an export, measured on exports of 1, 2 and 4 sessions (2026-12-18):
# about 20 KB a file, 0.6 KB a dataset and 60 bytes a chunk; counted at 2-3x.
HDF5_FILE_BYTES, HDF5_DATASET_BYTES, HDF5_CHUNK_BYTES = 64 << 10, 2 << 10, 128
WINDOW_COLUMNS = 6  # id, start_s, end_s, low_quality, label, split (beside two per sensor)
WINDOW_ROW_BYTES = 256  # one window's cells in them, labels and splits as fixed-width bytes
SESSION_ATTR = "saeda_dataset_session"


def _write_windows(group: h5py.Group, version: DatasetVersion, session_id: str) -> None:
    stored = version.session_group(session_id)
    state = version.labels(session_id)
    windows = group.create_group("windows")
    records = stored.windows
    windows["id"] = np.array([w.id for w in records], dtype=np.int64)
    windows["start_s"] = np.array([w.start_s for w in records], dtype=np.float64)
    windows["end_s"] = np.array([w.end_s for w in records], dtype=np.float64)
    windows["low_quality"] = np.array([w.low_quality for w in records], dtype=bool)
    windows["label"] = np.array([(state.label(w.id) or "").encode() for w in records], dtype="S")
    windows["split"] = np.array([s.encode() for s in stored.splits], dtype="S")
    for sensor in sorted(records[0].spans) if records else []:
        windows[f"{sensor}_start"] = np.array([w.spans[sensor].start for w in records], dtype=np.int64)
        windows[f"{sensor}_stop"] = np.array([w.spans[sensor].stop for w in records], dtype=np.int64)


def export_hdf5(target: str, out: str | Path, *, progress: Progress = SILENT) -> Path:
    """Write the version `target` to the HDF5 file `out` (which must not exist)."""
    out = Path(out)
    if out.exists():
        raise DatasetError(f"{out}: already exists; remove it or choose another name")
    version = open_version(target)
    check_free_space(out, "the export", _export_bytes(version), "the arrays uncompressed, the window columns and HDF5's own records")
    with written_whole(out) as tmp, h5py.File(tmp, "w") as f:
        f.attrs[ROOT_ATTR] = json.dumps(version.record.to_json())
        advance = progress.task("exporting", len(version.sessions()))
        for sid in version.sessions():
            stored = version.session_group(sid)
            group = f.create_group(layout.session_group(sid))
            group.attrs[SESSION_ATTR] = json.dumps(stored.to_json())
            for sensor in sorted(stored.session.sensors):
                for name in session_layout.ARRAYS:
                    array = version.array(sid, sensor, name)
                    data = group.create_dataset(
                        f"{sensor}/{name}",
                        shape=array.shape,
                        dtype=array.dtype,
                        chunks=array.chunks if array.shape[0] else None,
                        compression="gzip",
                        compression_opts=1,
                    )
                    for start, rows in integrity.batches(array):
                        data[start : start + len(rows)] = rows
            _write_windows(group, version, sid)
            advance(1)
    return out


def _object(f: h5py.File, name: str, kind: type[Any]) -> Any:
    """The group or dataset `name`, reached through hard links only, with its data inside the file."""
    node: Any = f
    for part in name.split("/"):
        if not isinstance(node, h5py.Group):
            raise DatasetError(f"{f.filename}: {node.name} is not a group; the file is not a whole saeda export")
        link = node.get(part, getlink=True)  # the link itself: never followed
        if link is None:
            raise DatasetError(f"{f.filename}: no object /{name}; the file is not a whole saeda export")
        if isinstance(link, (h5py.ExternalLink, h5py.SoftLink)):
            target = f"{link.filename}:{link.path}" if isinstance(link, h5py.ExternalLink) else link.path
            kind_of = "an external link" if isinstance(link, h5py.ExternalLink) else "a soft link"
            raise DatasetError(
                f"{f.filename}: /{name} is reached through {kind_of} (to {target}); import reads only objects stored in the file"
            )
        node = node[part]
    if not isinstance(node, kind):
        raise DatasetError(f"{f.filename}: /{name} is not a {'group' if kind is h5py.Group else 'dataset'}")
    if kind is h5py.Dataset and (node.is_virtual or node.external):
        where = "a virtual dataset (its data live in other datasets)" if node.is_virtual else f"external storage ({node.external[0][0]!r})"
        raise DatasetError(f"{f.filename}: /{name} keeps its data outside the file, in {where}; refused")
    return node


def _json_attr(node: Any, name: str, source: str) -> dict[str, Any]:
    """The JSON object held by string attribute `name` of `node`."""
    if name not in node.attrs:
        raise DatasetError(f"{source}: not a saeda dataset export (no {name!r} attribute at {node.name})")
    value = node.attrs[name]
    if not isinstance(value, str) or len(value) > integrity.MAX_METADATA_BYTES:
        raise DatasetError(
            f"{source}: attribute {name!r} at {node.name} must be JSON text of at most {integrity.MAX_METADATA_BYTES >> 20} MiB"
        )
    try:
        doc = json.loads(value)
    except json.JSONDecodeError as err:
        raise DatasetError(f"{source}: attribute {name!r} at {node.name} is not JSON ({err})") from err
    if not isinstance(doc, dict):
        raise DatasetError(f"{source}: attribute {name!r} at {node.name} must hold a JSON object, not {type(doc).__name__}")
    return doc


def _dataset(f: h5py.File, name: str, stored: SessionGroup, key: str, where: str) -> tuple[h5py.Dataset, int]:
    """Array `key` of a session and its chunk length, once its layout matches the session's records."""
    data = _object(f, f"{name}/{key}", h5py.Dataset)
    chunk_len = data.chunks[0] if data.chunks else max(1, data.shape[0])
    integrity.check_array_layout(stored, key, data.shape, data.dtype, (chunk_len, *data.shape[1:]), where)
    return data, chunk_len


def _copy_rows(data: h5py.Dataset, target: zarr.Array[Any], chunk_len: int, where: str) -> list[str]:
    """Copy `data` into `target` one chunk at a time; returns the hashes of its chunks."""
    found: list[str] = []
    for start in range(0, data.shape[0], chunk_len):
        rows = _stored_rows(data, start, chunk_len, where) if data.chunks else data[start : start + chunk_len]
        target[start : start + len(rows)] = rows
        found += integrity.chunk_hashes(rows, chunk_len)
    return found


def _filters(data: h5py.Dataset) -> tuple[int, ...]:
    plist = data.id.get_create_plist()
    return tuple(plist.get_filter(i)[0] for i in range(plist.get_nfilters()))


def _check_filters(data: h5py.Dataset, chunk_len: int, where: str) -> None:
    """A chunked array must be stored as export stores it: chunks of whole frames, deflated or not."""
    if data.chunks is None:
        return  # contiguous: no filter can apply, what it holds is its shape's bytes
    if data.chunks != (chunk_len, *data.shape[1:]):
        raise DatasetError(f"{where}: {data.name} is chunked {data.chunks}, not in whole frames as an export writes it; refused")
    filters = _filters(data)
    if filters not in EXPORT_FILTERS:
        raise DatasetError(
            f"{where}: {data.name} is stored with HDF5 filter(s) {list(filters)}; import reads only deflate "
            f"(filter {h5py.h5z.FILTER_DEFLATE}), as export writes, and bounds what it inflates to; refused"
        )


def _stored_rows(data: h5py.Dataset, start: int, chunk_len: int, where: str) -> np.ndarray:
    """The rows of the chunk at row `start`, read as stored and inflated here, bounded by its size:
    HDF5's deflate filter grows its buffer to whatever a chunk inflates to (2 MB of deflated
    zeros took an import to 2.27 GB)."""
    nbytes = math.prod(data.chunks) * data.dtype.itemsize
    what = f"{data.name} chunk {start // chunk_len}"
    try:
        mask, raw = data.id.read_direct_chunk((start,) + (0,) * (data.ndim - 1))
    except (KeyError, OSError, ValueError) as err:  # a chunk never written
        raise DatasetError(f"{where}: {what} is not stored ({str(err).splitlines()[0]}); the file is not a whole saeda export") from err
    if mask:
        raise DatasetError(f"{where}: {what} is stored with its filter skipped (mask {mask}); an export never does that, refused")
    try:
        raw = inflate_within(raw, nbytes, wbits=ZLIB_WBITS, what="deflated chunk") if _filters(data) else raw
    except ValueError as err:
        raise DatasetError(f"{where}: {what}: {err}") from err
    if len(raw) != nbytes:
        raise DatasetError(f"{where}: {what} holds {len(raw)} bytes, not the {nbytes} of its chunk; the file is damaged")
    return np.frombuffer(raw, dtype=data.dtype).reshape(data.chunks)[: data.shape[0] - start]


def _export_bytes(version: DatasetVersion) -> int:
    """At most what an export of `version` writes: HDF5 cannot fail cleanly on a disk that
    fills mid-write (the process crashed at exit with a segmentation fault), so the whole
    file must fit first. The arrays uncompressed, the window columns, the JSON attributes,
    and HDF5's own records, counted at 2-3x what exports of 1-4 sessions took."""
    need = HDF5_FILE_BYTES + len(json.dumps(version.record.to_json()))
    for sid in version.sessions():
        stored = version.session_group(sid)
        sensors = sorted(stored.session.sensors)
        arrays = [version.array(sid, sensor, name) for sensor in sensors for name in session_layout.ARRAYS]
        columns = WINDOW_COLUMNS + 2 * len(sensors)  # and <sensor>_start, <sensor>_stop
        need += sum(a.nbytes + HDF5_CHUNK_BYTES * -(-a.shape[0] // a.chunks[0]) for a in arrays) + len(json.dumps(stored.to_json()))
        need += HDF5_DATASET_BYTES * (len(arrays) + columns) + WINDOW_ROW_BYTES * len(stored.windows)
    return need


def _import_session(f: h5py.File, root: zarr.Group, sid: str) -> None:
    where = f"{f.filename} session {sid}"
    name = layout.session_group(sid)
    stored = SessionGroup.from_json(_json_attr(_object(f, name, h5py.Group), SESSION_ATTR, where), where)
    integrity.check_chunk_hashes(stored, where)
    arrays = {key: _dataset(f, name, stored, key, where) for key in sorted(stored.chunk_hashes)}  # all checked before any is read
    for data, chunk_len in arrays.values():
        _check_filters(data, chunk_len, where)
    group = root.create_group(name)
    for key, (data, chunk_len) in arrays.items():
        sensor, array_name = key.split("/")
        if sensor not in group:  # the sensor group's attributes, as a session folder has them
            group.create_group(sensor, attributes={"info": stored.session.sensors[sensor].to_json()})
        # Every chunk stored, even one equal to the fill value: a pack of this dataset must hold them all.
        target = group_at(group, sensor).create_array(
            array_name, shape=data.shape, chunks=(chunk_len, *data.shape[1:]), dtype=data.dtype, config={"write_empty_chunks": True}
        )
        found, expected = _copy_rows(data, target, chunk_len, where), list(stored.chunk_hashes[key])
        if found != expected:
            bad = next(
                (i for i, (a, b) in enumerate(zip(found, expected, strict=False)) if a != b), min(len(found), len(expected))
            )  # either may be shorter
            raise DatasetError(f"{f.filename}: {key} of session {sid} chunk {bad} does not match its stored sha256; the file is damaged")
    write_document(group, stored.to_json(), where)


def import_hdf5(source: str | Path, path: str | Path, *, progress: Progress = SILENT) -> str | None:
    """Create the dataset `path` from an exported HDF5 file; returns the version tagged (if any)."""
    source = Path(source)
    if not source.is_file():
        raise DatasetError(f"{source}: no such HDF5 file")
    where = location(path)
    if not where.is_s3 and where.path.exists() and (not where.path.is_dir() or any(where.path.iterdir())):
        raise DatasetError(f"{path}: already exists and is not empty; choose a new dataset path")
    try:
        f = h5py.File(source, "r")
    except OSError as err:
        raise DatasetError(f"{source}: not an HDF5 file ({str(err).splitlines()[0]})") from err
    # A folder is built under a hidden name, so a refused file leaves nothing; on S3 nothing
    # is visible before the one commit (a killed import leaves an empty repository, reused).
    with f, contextlib.nullcontext(where) if where.is_s3 else written_whole(where.path) as target:
        record = DatasetRecord.from_json(_json_attr(f, ROOT_ATTR, str(source)), str(source))  # refuses a newer major schema version
        repo = create_repository(target)
        session = repo.writable_session(layout.BRANCH)
        root = zarr.open_group(session.store, mode="w")
        write_dataset(root, record, str(source))
        root.create_group(layout.SESSIONS)
        advance = progress.task("importing", len(record.sessions))
        for sid in sorted(record.sessions):
            _import_session(f, root, sid)
            advance(1)
        snapshot = session.commit(f"import {source.name}")
        if record.release:
            repo.create_tag(record.release.version, snapshot)
    return record.release.version if record.release else None
