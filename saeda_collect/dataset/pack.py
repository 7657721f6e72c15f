"""Pack one version as a plain Zarr v3 zip (plus a .sha256), readable without saeda.

The stored bytes of every key are copied as they are (no re-encoding), so the
chunk hashes written with the version still verify inside the pack.

A pack comes from elsewhere, so `open_pack` trusts nothing in it before checking:
its .sha256, then every zip entry (a plain relative name, no link, no duplicate, a
declared size within what its metadata or chunk can hold: a 2 MB entry inflating to
1 GiB is refused unread), then the hierarchy against the version's own records
(every session's arrays present with their sensor's dtype and frame shape, one
chunk entry per stored hash: zarr would read a missing chunk as zeros), and no
entry outside it (a re-pack copies every entry).
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import re
import stat
import zipfile
from pathlib import Path
from typing import Any, NamedTuple, TypeVar

import zarr
from zarr.abc.store import Store

from saeda_collect.addresses import PACK_SUFFIX
from saeda_collect.bounded_codecs import use_bounded_codecs
from saeda_collect.dataset import layout
from saeda_collect.dataset.integrity import MAX_METADATA_BYTES, check_array_layout, check_chunk_hashes, sha256_file
from saeda_collect.dataset.repo import read_dataset
from saeda_collect.dataset.sessions import read_session_group
from saeda_collect.errors import DatasetError
from saeda_collect.outputs import written_whole
from saeda_collect.progress import SILENT, Progress
from saeda_collect.session.nodes import listed_value
from saeda_collect.zarr_private import buffer_prototype

METADATA = "zarr.json"
# Every part of an entry name: no empty part (a leading "/"), no "..", no "\\" or ":".
_NAME_PART = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")
# What codecs may add to a chunk's bytes, beyond 1/64 of them: zstd's bound is 1/256
# more plus a header, blosc's 16 bytes, crc32c's 4.
CODEC_SLACK = 4096
# What `_node` opens: the kind asked for is the kind returned.
NodeT = TypeVar("NodeT", zarr.Group, zarr.Array[Any])


async def _copy_keys(source: Store, target: Store, progress: Progress) -> int:
    keys = [k async for k in source.list()]
    advance = progress.task("packing", len(keys))
    prototype = buffer_prototype()
    for key in keys:
        value = await listed_value(source, key, prototype)
        await target.set(key, value)
        advance(1)
    return len(keys)


def pack_version(target: str, out: str | Path, *, progress: Progress = SILENT) -> Path:
    """Write `target` (PATH@VERSION) to `out` (*.zarr.zip) and `out`.sha256; returns the sha256 path."""
    from saeda_collect.dataset.reader import open_root_of  # reader sits above this module: it opens packs with open_pack

    out = Path(out)
    if not out.name.endswith(PACK_SUFFIX):
        raise DatasetError(f"{out}: a pack file name must end with {PACK_SUFFIX}")
    if out.exists():
        raise DatasetError(f"{out}: already exists; remove it or choose another name")
    root, _ = open_root_of(target)
    sha_path = out.with_name(out.name + ".sha256")
    with written_whole(out) as tmp:
        store = zarr.storage.ZipStore(tmp, mode="w")
        try:
            asyncio.run(_copy_keys(root.store, store, progress))
        except BaseException:
            with contextlib.suppress(Exception):  # closing a half-written zip can fail too (a full disk); the temporary file goes anyway
                store.close()
            raise
        store.close()
        with written_whole(sha_path) as sha_tmp:  # before the pack's rename: a pack never lacks its hash
            sha_tmp.write_text(f"{sha256_file(tmp)}  {out.name}\n")
    return sha_path


def check_pack(path: str | Path) -> str:
    """Compare a pack with its .sha256 file and return the sha256; DatasetError names both when they differ."""
    path = Path(path)
    sha_path = path.with_name(path.name + ".sha256")
    if not sha_path.is_file():
        raise DatasetError(f"{path}: no {sha_path.name} beside it; cannot check the pack's sha256")
    expected = (sha_path.read_text(errors="replace").split() or [""])[0]
    found = sha256_file(path)
    if found != expected:
        raise DatasetError(f"{path}: sha256 {found[:12]}... differs from {expected[:12]}... in {sha_path.name}; the pack is damaged")
    return found


def open_pack(path: str | Path) -> tuple[zarr.Group, str]:
    """The root group of a pack (read only) and its sha256, once the pack is checked (see the module's doc)."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: no such pack file")
    use_bounded_codecs()
    sha256 = check_pack(path)
    try:
        with zipfile.ZipFile(path) as zf:
            infos = zf.infolist()
    except zipfile.BadZipFile as err:
        raise DatasetError(f"{path}: not a zip file ({err})") from err
    sizes = _entry_sizes(path, infos)
    root = _node(path, None, "", zarr.Group)
    metadata, chunks = _layout(path, root)
    _check_chunk_entries(path, sizes, chunks)
    stray = next((name for name in sizes if name not in metadata and name not in chunks), None)
    if stray is not None:
        raise DatasetError(f"{path}: entry {stray!r} is not part of the version (no group or array of it has that name); refused")
    return root, sha256


def _entry_sizes(path: Path, infos: list[zipfile.ZipInfo]) -> dict[str, int]:
    """Each entry's declared (inflated) size, once its name, kind and metadata size pass."""
    sizes: dict[str, int] = {}
    for info in infos:
        name = info.filename
        if not all(_NAME_PART.fullmatch(part) for part in name.split("/")):
            raise DatasetError(
                f"{path}: entry {name!r} is not a plain relative name (absolute, '..', a backslash or an odd character); refused"
            )
        if stat.S_ISLNK(info.external_attr >> 16):
            raise DatasetError(f"{path}: entry {name!r} is a symbolic link; a pack holds only plain files")
        if name in sizes:
            raise DatasetError(f"{path}: entry {name!r} appears twice; a reader could not tell which one is the version's")
        if name.rpartition("/")[2] == METADATA and info.file_size > MAX_METADATA_BYTES:
            raise DatasetError(
                f"{path}: entry {name!r} inflates to {info.file_size} bytes, "
                f"over the {MAX_METADATA_BYTES >> 20} MiB limit of a {METADATA}; refused unread"
            )
        sizes[name] = info.file_size
    return sizes


def _node(path: Path, root: zarr.Group | None, name: str, kind: type[NodeT]) -> NodeT:
    """Group or array `name` ("" for the root), or the one-line reason it cannot be opened."""
    what = "group" if kind is zarr.Group else "array"
    entry = f"{name}/{METADATA}" if name else METADATA
    try:
        node = zarr.open_group(zarr.storage.ZipStore(path, mode="r"), mode="r") if root is None else root[name]
    except (KeyError, FileNotFoundError) as err:
        raise DatasetError(f"{path}: no {what} {name or '/'} (no entry {entry!r}); the pack is incomplete") from err
    except (ValueError, TypeError, zipfile.BadZipFile) as err:  # bad JSON, unknown dtype or codec, a failed CRC
        raise DatasetError(f"{path}: entry {entry!r} is not valid zarr {what} metadata ({str(err).splitlines()[0]})") from err
    if not isinstance(node, kind):
        raise DatasetError(f"{path}: {name or '/'} is not a {what} (entry {entry!r})")
    return node


class _Chunk(NamedTuple):
    array: str  # its array's path in the pack
    number: int  # along axis 0, the only chunked axis (check_array_layout)
    nbytes: int  # decoded


def _layout(path: Path, root: zarr.Group) -> tuple[set[str], dict[str, _Chunk]]:
    """The metadata entries of the version's hierarchy, and its chunk entries."""
    record = read_dataset(root, str(path))
    metadata = {METADATA, f"{layout.SESSIONS}/{METADATA}"}
    chunks: dict[str, _Chunk] = {}
    _node(path, root, layout.SESSIONS, zarr.Group)
    for sid in sorted(record.sessions):
        name = layout.session_group(sid)
        _node(path, root, name, zarr.Group)
        group = read_session_group(root, sid, str(path))
        check_chunk_hashes(group, f"{path} session {sid}")
        metadata.add(f"{name}/{METADATA}")
        for key in sorted(group.chunk_hashes):
            array = _node(path, root, f"{name}/{key}", zarr.Array)
            check_array_layout(group, key, array.shape, array.dtype, array.chunks, f"{path} session {sid}")
            metadata |= {f"{name}/{key.split('/')[0]}/{METADATA}", f"{array.path}/{METADATA}"}
            chunks |= _chunk_entries(array)
    return metadata, chunks


def _chunk_entries(array: zarr.Array[Any]) -> dict[str, _Chunk]:
    """Entry name -> the chunk it holds, for every chunk of `array`."""
    nbytes = math.prod(array.chunks) * array.dtype.itemsize
    rest = (0,) * (array.ndim - 1)
    n_chunks = -(-array.shape[0] // array.chunks[0])
    return {f"{array.path}/{array.metadata.encode_chunk_key((i, *rest))}": _Chunk(array.path, i, nbytes) for i in range(n_chunks)}


def _check_chunk_entries(path: Path, sizes: dict[str, int], chunks: dict[str, _Chunk]) -> None:
    """Every chunk of the version is an entry of the pack, none larger than its chunk can hold encoded."""
    for name, chunk in chunks.items():
        if name not in sizes:
            raise DatasetError(
                f"{path}: {chunk.array} chunk {chunk.number} is missing (no entry {name!r}); "
                "a reader would see zeros there, so the pack is refused"
            )
        limit = chunk.nbytes + chunk.nbytes // 64 + CODEC_SLACK
        if sizes[name] > limit:
            raise DatasetError(
                f"{path}: entry {name!r} inflates to {sizes[name]} bytes, more than one chunk of {chunk.array} "
                f"can hold ({chunk.nbytes} bytes decoded, at most {limit} encoded); refused unread"
            )
