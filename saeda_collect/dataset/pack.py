"""Pack one version as a plain Zarr v3 zip (plus a .sha256), readable without saeda.

The stored bytes of every key are copied as they are (no re-encoding), so the
chunk hashes written with the version still verify inside the pack.
"""

from __future__ import annotations

import asyncio
from pathlib import Path

import zarr
from rich.progress import Progress
from zarr.core.buffer import default_buffer_prototype

from saeda_collect.dataset import layout
from saeda_collect.dataset.integrity import sha256_file
from saeda_collect.dataset.reader import open_root_of
from saeda_collect.errors import DatasetError
from saeda_collect.outputs import written_whole


async def _copy_keys(source: zarr.abc.store.Store, target: zarr.abc.store.Store, progress: Progress) -> int:
    keys = [k async for k in source.list()]
    bar = progress.add_task("packing", total=len(keys))
    prototype = default_buffer_prototype()
    for key in keys:
        value = await source.get(key, prototype)
        await target.set(key, value)
        progress.advance(bar)
    return len(keys)


def pack_version(target: str, out: str | Path, *, show_progress: bool = False) -> Path:
    """Write `target` (PATH@VERSION) to `out` (*.zarr.zip) and `out`.sha256; returns the sha256 path."""
    out = Path(out)
    if not out.name.endswith(layout.PACK_SUFFIX):
        raise DatasetError(f"{out}: a pack file name must end with {layout.PACK_SUFFIX}")
    if out.exists():
        raise DatasetError(f"{out}: already exists; remove it or choose another name")
    root, _ = open_root_of(target)
    sha_path = out.with_name(out.name + ".sha256")
    with written_whole(out) as tmp:
        store = zarr.storage.ZipStore(tmp, mode="w")
        with Progress(disable=not show_progress, transient=True) as progress:
            asyncio.run(_copy_keys(root.store, store, progress))
        store.close()
        with written_whole(sha_path) as sha_tmp:  # before the pack's rename: a pack never lacks its hash
            sha_tmp.write_text(f"{sha256_file(tmp)}  {out.name}\n")
    return sha_path


def check_pack(path: str | Path) -> None:
    """Compare a pack with its .sha256 file; DatasetError names both when they differ."""
    path = Path(path)
    sha_path = path.with_name(path.name + ".sha256")
    if not sha_path.is_file():
        raise DatasetError(f"{path}: no {sha_path.name} beside it; cannot check the pack's sha256")
    expected = sha_path.read_text().split()[0]
    found = sha256_file(path)
    if found != expected:
        raise DatasetError(f"{path}: sha256 {found[:12]}... differs from {expected[:12]}... in {sha_path.name}; the pack is damaged")
