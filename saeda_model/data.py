"""Windows of a dataset version as tensors, for the trainers: a torch Dataset and its loader.

`WindowDataset` is a torch Dataset over a split of a version; every item holds the
SAME window of every requested sensor (the rig's pairs), made into images by the
version's `WindowTransform` (saeda_model/transform.py). Windows without a label
(sessions captured with `--unlabelled`) are in the train split as pairs only:
ask for them with `include_unlabelled=True`; their label is None.
Decoded windows are kept in memory after their first read; with `cache=FOLDER` a
decoded split is written there instead, streamed into one .npy per sensor under the
version's content key (Icechunk snapshot id or pack sha256) and the transform, and
memory-mapped: `arrays` then returns `Rows` that training reads a minibatch at a time,
so a split whose images exceed RAM trains; later runs map it instead of decoding
again (a new snapshot is a new key). Under torchrun each rank decodes its share of a
split (a DistributedSampler) and the shares are gathered, so every rank holds every
window; with a cache folder each node's first rank writes it and the others map it.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, Sampler

from saeda_collect.dataset.reader import DatasetVersion, open_version
from saeda_collect.errors import DatasetError
from saeda_collect.outputs import written_whole
from saeda_model.distributed import decode_sampler, leader_first, union, world_size
from saeda_model.rows import Rows
from saeda_model.transform import WindowTransform

DECODE_BATCH = 64  # windows per DataLoader batch when decoding a split
CACHE_LAYOUT = 1  # bump when what a cache folder holds changes


class WindowDataset(Dataset):
    """The windows of one split (or all, split=None) of a version, every sensor paired.

    Item i: ({sensor: (C, H, W) float32 tensor}, label) with the label a class name
    (classification), the regression target (float), or None for an unlabelled window.
    """

    def __init__(
        self,
        version: DatasetVersion | str,
        transform: WindowTransform,
        *,
        split: str | None = "train",
        include_unlabelled: bool = False,
        include_low_quality: bool = False,
        cache: Path | None = None,
    ) -> None:
        self.version = open_version(version) if isinstance(version, str) else version
        self.transform, self.sensors = transform, list(transform.sensors)
        table = self.version.window_table(include_low_quality=include_low_quality, include_unlabelled=include_unlabelled)
        self.table = (table if split is None else table[table["split"] == split]).reset_index(drop=True)
        missing = [s for s in self.sensors if f"{s}_start" not in self.table.columns]
        if missing:
            raise DatasetError(f"{self.version.address}: no sensor {missing[0]!r} in this version (sensors: {self._known()})")
        self.is_regression = self.version.task.kind == "regression"
        self._y = self._labels()
        self._cache: dict[int, dict[str, np.ndarray]] = {}
        self._sessions: dict[str, Any] = {}
        self._mapped: dict[str, np.ndarray] = {}  # sensor -> (N, C, H, W) from the cache folder
        selection = {"split": split, "unlabelled": include_unlabelled, "low_quality": include_low_quality}
        self.cache_folder = None if cache is None else self._cache_entry(Path(cache), selection)

    def _cache_entry(self, cache: Path, selection: dict[str, Any]) -> Path:
        """cache / content key of the version / digest of the transform and the windows chosen
        (the origin left out: one version reached by two paths is one entry)."""
        key = {"layout": CACHE_LAYOUT, **selection, "transform": self.transform.to_dict() | {"origin": ""}}
        return cache / self.version.content_key / hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:20]

    def _known(self) -> str:
        return ", ".join(sorted(c[: -len("_start")] for c in self.table.columns if c.endswith("_start")))

    def __len__(self) -> int:
        return len(self.table)

    def _labels(self) -> np.ndarray:
        values = self.table["target" if self.is_regression else "label"].to_numpy(dtype=object)
        kind = float if self.is_regression else str
        return np.array([kind(v) if labelled else None for v, labelled in zip(values, self.labelled, strict=True)], dtype=object)

    @property
    def labelled(self) -> np.ndarray:
        """Bool per window: has a label (False: a pairs-only window)."""
        return self.table["labelled"].to_numpy(dtype=bool) if "labelled" in self.table else np.ones(len(self.table), bool)

    def labels(self, rows: Sequence[int] | np.ndarray | None = None) -> np.ndarray:
        """Class names (object array) or regression targets (float64) of labelled `rows`."""
        y = self._y if rows is None else self._y[np.asarray(rows, dtype=int)]
        if any(v is None for v in y):
            raise DatasetError(f"{self.version.address}: asked for labels of unlabelled windows")
        return y.astype(np.float64) if self.is_regression else y

    def images(self, i: int) -> dict[str, np.ndarray]:
        """The (C, H, W) float32 image of window i for every sensor (cached)."""
        if self._mapped:
            return {s: np.array(a[i]) for s, a in self._mapped.items()}  # a writable copy, as torch wants
        if i in self._cache:
            return self._cache[i]
        row = self.table.iloc[i]
        sid = row["session_id"]
        session = self._sessions.setdefault(sid, self.version.session(sid))
        decoded = {
            s: self.transform.window_image(session, s, int(row[f"{s}_start"]), int(row[f"{s}_stop"]), float(row["start_s"]))
            for s in self.sensors
        }
        if self.cache_folder is None:  # with a cache folder, decode() streams them there instead
            self._cache[i] = decoded
        return decoded

    def __getitem__(self, i: int) -> tuple[dict[str, torch.Tensor], Any]:
        return {s: torch.from_numpy(a) for s, a in self.images(i).items()}, self._y[i]

    def arrays(self, sensor: str, rows: Sequence[int] | np.ndarray | None = None) -> np.ndarray | Rows:
        """(N, C, H, W) float32 of `sensor` over `rows` (default: every window): a numpy
        stack, or `Rows` of the memory-mapped cache file (read when indexed)."""
        if self._mapped:
            return Rows(self._mapped[sensor], None if rows is None else np.asarray(rows, dtype=int))
        rows = range(len(self)) if rows is None else rows
        images = [self.images(int(i))[sensor] for i in rows]
        if not images:
            raise DatasetError(f"{self.version.address}: no windows to stack for sensor {sensor!r}")
        return np.stack(images)

    def decode(self, on_batch: Callable[[int], None] | None = None) -> None:
        """Decode every window now through the DataLoader (the path training reads by),
        or map them from the cache folder where an earlier decode left them."""
        if self.cache_folder is not None and len(self):
            with leader_first():  # under torchrun: one writer per node, the other ranks map its files
                if not self._map_cached():
                    self._write_cache(on_batch)
                    self._map_cached()
            if on_batch is not None:
                on_batch(len(self))
            return
        # under torchrun each rank decodes its share, then every rank holds them all
        loader = paired_loader(self, batch_size=DECODE_BATCH, shuffle=False, sampler=decode_sampler(self))
        for done, _ in enumerate(loader, start=1):
            if on_batch is not None:
                on_batch(min(done * DECODE_BATCH * world_size(), len(self)))
        self._cache = union(self._cache)

    def _cache_file(self, sensor: str) -> Path:
        return self.cache_folder / f"{sensor}.npy"  # type: ignore[operator]

    def _map_cached(self) -> bool:
        """Map the cached images if every sensor's file is there with the expected shape."""
        mapped = {}
        for s in self.sensors:
            try:
                a = np.load(self._cache_file(s), mmap_mode="r", allow_pickle=False)
            except (OSError, ValueError):
                return False
            if a.dtype != np.float32 or a.shape != (len(self), *self.transform.input_shape(s)):
                return False
            mapped[s] = a
        self._mapped = mapped
        return True

    def _write_cache(self, on_batch: Callable[[int], None] | None) -> None:
        """Stream the DataLoader's batches into one .npy per sensor (memory: one batch),
        each written whole (outputs.written_whole: renamed when complete, else removed)."""
        self.cache_folder.mkdir(parents=True, exist_ok=True)  # type: ignore[union-attr]
        with contextlib.ExitStack() as files:
            tmp = {s: files.enter_context(written_whole(self._cache_file(s))) for s in self.sensors}
            out = {
                s: np.lib.format.open_memmap(tmp[s], mode="w+", dtype=np.float32, shape=(len(self), *self.transform.input_shape(s)))
                for s in self.sensors
            }
            done = 0
            for images, _ in paired_loader(self, batch_size=DECODE_BATCH, shuffle=False):
                for s in self.sensors:
                    out[s][done : done + len(images[s])] = images[s].numpy()
                done += len(images[self.sensors[0]])
                if on_batch is not None:
                    on_batch(done)
            for mapped in out.values():
                mapped.flush()


def _collate(batch: list[tuple[dict[str, torch.Tensor], Any]]) -> tuple[dict[str, torch.Tensor], list[Any]]:
    sensors = batch[0][0].keys()
    return {s: torch.stack([item[0][s] for item in batch]) for s in sensors}, [item[1] for item in batch]


def paired_loader(
    dataset: WindowDataset, *, batch_size: int = 32, shuffle: bool = True, seed: int = 0, sampler: Sampler | None = None
) -> DataLoader:
    """Minibatches ({sensor: (B, C, H, W)}, [labels]) holding the same windows in every sensor
    (of `sampler`'s items, e.g. one rank's share, where given)."""
    generator = torch.Generator().manual_seed(seed)
    return DataLoader(dataset, batch_size=batch_size, shuffle=shuffle, sampler=sampler, generator=generator, collate_fn=_collate)
