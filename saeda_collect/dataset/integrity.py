"""Content hashes of every array chunk, written when a session enters a dataset.

Neither Icechunk nor zarr's default zstd codec notices a flipped byte on read,
so each chunk's decoded bytes are hashed (sha256) when written and `verify`
recomputes them. Hashes are of the decoded data, so they hold in a pack or an
HDF5 export too. A session's content hash is the hash of its chunk hashes.

A pack or an HDF5 file comes from elsewhere: before any chunk of it is read, each
array is checked against what its session recorded (`check_session_doc`,
`check_array_layout`), so a claimed shape or chunk size can neither read zeros
nor allocate what it claims.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import zarr

from saeda_collect.dataset import layout
from saeda_collect.errors import DatasetError
from saeda_collect.records.dataset import DatasetRecord, SessionGroup
from saeda_collect.session import layout as session_layout
from saeda_collect.session.nodes import array_at, group_at, read_rows

BATCH_CHUNKS = 64  # chunks read or written per zarr call (zarr parallelises inside a call)
BATCH_BYTES = 64 << 20  # and at most about this many decoded bytes per call
# One decoded chunk: a session's chunks hold about a second of frames (under 1 MiB for
# today's sensors); a file claiming more is refused before anything is decoded.
MAX_CHUNK_BYTES = 16 << 20
# A zarr.json of a pack, or a JSON attribute of an HDF5 export: a session group's grows
# by about 2 MB per hour of frames (a sha256 per chunk, the windows).
MAX_METADATA_BYTES = 32 << 20


def chunk_hashes(data: np.ndarray, chunk_len: int) -> list[str]:
    """sha256 of each run of `chunk_len` rows of `data` (the last may be shorter)."""
    data = np.ascontiguousarray(data)
    return [hashlib.sha256(data[i : i + chunk_len].data.cast("B")).hexdigest() for i in range(0, len(data), chunk_len)]


def batch_rows(chunks: tuple[int, ...], itemsize: int) -> int:
    """Rows per read: whole chunks, at most BATCH_CHUNKS of them and, past one, about BATCH_BYTES."""
    per_chunk = max(1, math.prod(chunks) * itemsize)
    return chunks[0] * max(1, min(BATCH_CHUNKS, BATCH_BYTES // per_chunk))


def batches(array: zarr.Array[Any]) -> Iterator[tuple[int, np.ndarray]]:
    """(first row, rows) of `array` in whole-chunk batches along axis 0."""
    step = batch_rows(array.chunks, array.dtype.itemsize)
    for start in range(0, array.shape[0], step):
        yield start, read_rows(array, start, start + step)


def array_hashes(array: zarr.Array[Any]) -> list[str]:
    hashes: list[str] = []
    for _, rows in batches(array):
        hashes += chunk_hashes(rows, array.chunks[0])
    return hashes


def content_hash(hashes: dict[str, list[str]]) -> str:
    """One sha256 over every array's chunk hashes, in a fixed order."""
    text = json.dumps({k: hashes[k] for k in sorted(hashes)}, separators=(",", ":"))
    return "sha256:" + hashlib.sha256(text.encode()).hexdigest()


def session_arrays(sensors: list[str]) -> list[str]:
    return [layout.array_key(s, a) for s in sorted(sensors) for a in session_layout.ARRAYS]


def check_chunk_hashes(group: SessionGroup, source: str) -> None:
    """Refuse a session group whose chunk hashes do not list exactly its arrays (its
    documents were checked when it was parsed)."""
    want = sorted(session_arrays(list(group.session.sensors)))
    if sorted(group.chunk_hashes) != want:
        raise DatasetError(f"{source}: chunk_hashes lists {sorted(group.chunk_hashes)}, expected one entry per array: {want}")


def check_array_layout(
    group: SessionGroup, key: str, shape: tuple[int, ...], dtype: np.dtype, chunks: tuple[int, ...], source: str
) -> None:
    """Refuse array `key` of a session (`group`, passed by `check_chunk_hashes`) unless its dtype and
    frame shape are its sensor's, a chunk decodes to at most MAX_CHUNK_BYTES and it has one
    chunk per stored hash. Needs only the metadata: call it before reading any chunk."""
    sensor, name = key.split("/")
    info = group.session.sensors[sensor]
    want_dtype, frame = (info.dtype, list(info.shape)) if name == session_layout.FRAMES else ("int64", [])
    where = f"{source}: {key}"
    if str(dtype) != want_dtype:
        raise DatasetError(f"{where}: dtype {dtype}, but the session records {want_dtype}")
    if list(shape[1:]) != frame or list(chunks[1:]) != frame:
        raise DatasetError(f"{where}: frame shape {list(shape[1:])} in chunks of {list(chunks[1:])}, but the session records {frame}")
    nbytes = chunks[0] * math.prod(frame) * np.dtype(dtype).itemsize
    if nbytes > MAX_CHUNK_BYTES:
        raise DatasetError(f"{where}: a chunk of {chunks[0]} rows decodes to {nbytes} bytes, over the {MAX_CHUNK_BYTES >> 20} MiB limit")
    n_chunks, n_hashes = -(-shape[0] // chunks[0]), len(group.chunk_hashes[key])
    if n_chunks != n_hashes:
        raise DatasetError(f"{where}: {shape[0]} rows make {n_chunks} chunks of {chunks[0]}, but the version wrote {n_hashes} chunk hashes")


@dataclass(frozen=True)
class Problem:
    session_id: str
    array: str  # e.g. "sessions/<id>/lidar/frames"
    chunk: int | None  # None: the whole array (missing, unreadable, wrong length)
    detail: str

    def __str__(self) -> str:
        where = f"{self.array} chunk {self.chunk}" if self.chunk is not None else self.array
        return f"{where}: {self.detail}"


def verify_session(group: zarr.Group, session_id: str, stored: dict[str, list[str]]) -> list[Problem]:
    """Recompute every chunk hash of one session group and compare with `stored`."""
    problems = []
    for key, expected in sorted(stored.items()):
        try:
            array = array_at(group, key)
        except KeyError:
            problems.append(Problem(session_id, f"{layout.session_group(session_id)}/{key}", None, "missing"))
            continue
        problems += verify_array(array, session_id, key, expected)
    return problems


def verify_array(array: zarr.Array[Any], session_id: str, key: str, expected: list[str]) -> list[Problem]:
    """Recompute every chunk hash of one array (`key`: "sensor/name") and compare with `expected`."""
    name = f"{layout.session_group(session_id)}/{key}"
    problems = []
    n_chunks = -(-array.shape[0] // array.chunks[0])
    if n_chunks != len(expected):
        problems.append(Problem(session_id, name, None, f"{n_chunks} chunks, expected {len(expected)}"))
    for i, found in enumerate(_chunk_hashes_or_errors(array)):
        if i < len(expected) and found != expected[i]:
            detail = (
                found[1:]
                if found.startswith("!")
                else f"sha256 {found[:12]}... differs from {expected[i][:12]}... written with the version"
            )
            problems.append(Problem(session_id, name, i, detail))
    return problems


def _chunk_hashes_or_errors(array: zarr.Array[Any]) -> Iterator[str]:
    """Each chunk's hash, or "!unreadable ..." for a chunk that fails to decode."""
    length = array.chunks[0]
    step = batch_rows(array.chunks, array.dtype.itemsize)
    for start in range(0, array.shape[0], step):
        try:
            yield from chunk_hashes(read_rows(array, start, start + step), length)
        except Exception:  # a corrupted chunk may fail to decode: find it chunk by chunk
            for i in range(start, min(start + step, array.shape[0]), length):
                try:
                    yield from chunk_hashes(read_rows(array, i, i + length), length)
                except Exception as err:
                    yield f"!unreadable ({type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''})"


def verify_root(root: zarr.Group, source: str) -> list[Problem]:
    """Every chunk of every session of one version (root group) against its stored hashes."""
    problems = []
    for session_id in sorted(DatasetRecord.from_json(dict(root.attrs), source).sessions):
        group = group_at(root, layout.session_group(session_id))
        hashes = SessionGroup.from_json(dict(group.attrs), f"{source} session {session_id}").chunk_hashes
        problems += verify_session(group, session_id, {key: list(v) for key, v in hashes.items()})
    return problems


def sha256_file(path: Path) -> str:
    """Hex sha256 of a file's bytes, read 1 MiB at a time."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
