"""Members of a zarr group by kind.

`group[path]` may be an array or a group; code that expects one kind treats a member of the
other kind as missing (the KeyError zarr raises for an absent member), so a damaged or foreign
hierarchy fails where its callers already report a missing member.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import zarr
from zarr.abc.store import Store
from zarr.core.buffer import Buffer, BufferPrototype


def array_at(group: zarr.Group, path: str) -> zarr.Array[Any]:
    """The array at `path` under `group`; KeyError(path) if there is none (or a group is there)."""
    node = group[path]
    if not isinstance(node, zarr.Array):
        raise KeyError(path)
    return node


def read_rows(array: zarr.Array[Any], start: int | None = None, stop: int | None = None) -> np.ndarray:
    """Rows [start, stop) of `array`: zarr types a read as any array-like or a scalar, but a
    slice of an array on numpy buffers (every array here) is an ndarray, which asarray returns as is."""
    return np.asarray(array[start:stop])


def group_at(group: zarr.Group, path: str) -> zarr.Group:
    """The group at `path` under `group`; KeyError(path) if there is none (or an array is there)."""
    node = group[path]
    if not isinstance(node, zarr.Group):
        raise KeyError(path)
    return node


async def listed_value(store: Store, key: str, prototype: BufferPrototype) -> Buffer:
    """The value of `key`, which `store.list()` just gave; KeyError(key) if it is gone since."""
    value = await store.get(key, prototype)
    if value is None:
        raise KeyError(key)
    return value
