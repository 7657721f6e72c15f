"""Content hashes of every array chunk, written when a session enters a dataset.

Neither Icechunk nor zarr's default zstd codec notices a flipped byte on read,
so each chunk's decoded bytes are hashed (sha256) when written and `verify`
recomputes them. Hashes are of the decoded data, so they hold in a pack or an
HDF5 export too. A session's content hash is the hash of its chunk hashes.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import zarr

from saeda_collect.dataset import layout
from saeda_collect.session import layout as session_layout

BATCH_CHUNKS = 64  # chunks read or written per zarr call (zarr parallelises inside a call)


def chunk_hashes(data: np.ndarray, chunk_len: int) -> list[str]:
    """sha256 of each run of `chunk_len` rows of `data` (the last may be shorter)."""
    data = np.ascontiguousarray(data)
    return [hashlib.sha256(memoryview(data[i : i + chunk_len]).cast("B")).hexdigest() for i in range(0, len(data), chunk_len)]


def batches(array: zarr.Array) -> Iterator[tuple[int, np.ndarray]]:
    """(first row, rows) of `array` in whole-chunk batches along axis 0."""
    step = array.chunks[0] * BATCH_CHUNKS
    for start in range(0, array.shape[0], step):
        yield start, array[start : start + step]


def array_hashes(array: zarr.Array) -> list[str]:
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
        name = f"{layout.session_group(session_id)}/{key}"
        try:
            array = group[key]
        except KeyError:
            problems.append(Problem(session_id, name, None, "missing"))
            continue
        n_chunks = -(-array.shape[0] // array.chunks[0])
        if n_chunks != len(expected):
            problems.append(Problem(session_id, name, None, f"{n_chunks} chunks, expected {len(expected)}"))
        for i, found in enumerate(_chunk_hashes_or_errors(array)):
            if i < len(expected) and found != expected[i]:
                detail = found[1:] if found.startswith("!") else f"sha256 {found[:12]}... differs from {expected[i][:12]}... written with the version"
                problems.append(Problem(session_id, name, i, detail))
    return problems


def _chunk_hashes_or_errors(array: zarr.Array) -> Iterator[str]:
    """Each chunk's hash, or "!unreadable ..." for a chunk that fails to decode."""
    length = array.chunks[0]
    step = length * BATCH_CHUNKS
    for start in range(0, array.shape[0], step):
        try:
            yield from chunk_hashes(array[start : start + step], length)
        except Exception:  # a corrupted chunk may fail to decode: find it chunk by chunk
            for i in range(start, min(start + step, array.shape[0]), length):
                try:
                    yield from chunk_hashes(array[i : i + length], length)
                except Exception as err:
                    yield f"!unreadable ({type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''})"


def verify_root(root: zarr.Group, source: str) -> list[Problem]:
    """Every chunk of every session of one version (root group) against its stored hashes."""
    from saeda_collect.dataset.repo import read_attrs  # repo sits above this module

    problems = []
    for session_id in sorted(read_attrs(root, source)["sessions"]):
        group = root[layout.session_group(session_id)]
        doc = read_attrs(group, f"{source} session {session_id}")
        problems += verify_session(group, session_id, doc["chunk_hashes"])
    return problems


def sha256_file(path: Path) -> str:
    """Hex sha256 of a file's bytes, read 1 MiB at a time."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
