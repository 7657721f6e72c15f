"""Images read a minibatch at a time: what lets a run train on more decoded windows than fit in RAM.

`Rows` is a selection of rows of an (N, C, H, W) array that stays where it is (in
memory, or a memory-mapped .npy that `saeda train --cache` wrote); indexing it reads
only the rows asked for. Every method's `fit`, `predict` and `embed_*` take a `Rows`
wherever they take an array. `ScaledRows` is how a method holds its training images:
the array (or `Rows`) and the domain's `Scaler`, scaling the rows of one step when the
step asks for them. Scaling is elementwise, so a minibatch is bit-identical to the same
rows of the eagerly scaled array.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

if TYPE_CHECKING:
    from saeda_model.scaling import Scaler

CHUNK_ROWS = 256  # rows read at once when a whole array is streamed (statistics, inference)


class Rows:
    """Rows `index` (default: all) of an (N, C, H, W) array, read on demand."""

    def __init__(self, images: np.ndarray, index: np.ndarray | None = None) -> None:
        if images.ndim != 4:
            raise ValueError(f"images of shape {images.shape}: expected (N, C, H, W)")
        self.images = images
        self.index = np.arange(len(images)) if index is None else np.asarray(index, dtype=np.int64)

    @property
    def shape(self) -> tuple[int, ...]:
        return (len(self.index), *self.images.shape[1:])

    @property
    def dtype(self) -> np.dtype:
        return self.images.dtype

    @property
    def ndim(self) -> int:
        return 4

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, which: Any) -> np.ndarray:
        """The rows `which` (an int array, a slice or a tensor of positions) as an in-memory array."""
        return np.asarray(self.images[self.index[_positions(which)]])

    def take(self, positions: np.ndarray) -> Rows:
        """A selection of these rows, still unread."""
        return Rows(self.images, self.index[positions])

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        """Every row in memory, for numpy code that needs them all (e.g. a t-SNE picture)."""
        return np.asarray(self[:], dtype=dtype)


def chunks(images: np.ndarray | Rows, size: int = CHUNK_ROWS) -> Iterator[np.ndarray]:
    """Consecutive blocks of at most `size` rows of an array or `Rows`, in memory one at a time."""
    for start in range(0, len(images), size):
        yield np.asarray(images[start : start + size])


class ScaledRows:
    """A domain's images scaled into [0, 1] on demand; indexing returns float32 tensors."""

    def __init__(self, images: np.ndarray | Rows, scaler: Scaler, device: torch.device | str = "cpu") -> None:
        self.rows = images if isinstance(images, Rows) else Rows(images)
        self.scaler, self.device = scaler, device

    @property
    def shape(self) -> tuple[int, ...]:
        return self.rows.shape

    def __len__(self) -> int:
        return len(self.rows)

    def __getitem__(self, which: Any) -> torch.Tensor:
        return torch.from_numpy(self.scaler.transform(self.rows[which])).to(self.device)

    def take(self, positions: np.ndarray) -> ScaledRows:
        return ScaledRows(self.rows.take(positions), self.scaler, self.device)


def take(rows: torch.Tensor | ScaledRows, positions: np.ndarray) -> torch.Tensor | ScaledRows:
    """Rows `positions` of a tensor (indexed now) or of `ScaledRows` (still unread)."""
    if isinstance(rows, ScaledRows):
        return rows.take(positions)
    return rows[torch.from_numpy(np.asarray(positions, dtype=np.int64))]


def _positions(which: Any) -> Any:
    if isinstance(which, torch.Tensor):
        return which.cpu().numpy()
    return which
