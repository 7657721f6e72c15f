"""Training under torchrun: N processes optimise the objective of one process with the same global batch.

Every rank holds every row and draws the same global minibatch from the same seeded rng,
so sampling and stopping agree. `spread(fn, x)` runs `fn` on this rank's contiguous block
of the global batch `x` and all-gathers the outputs with their gradients, so every loss
is computed as in one process, over the global batch, and identically on every rank.

Gradients: on rank r the gather's backward sums the ranks' (identical) gradients of
block r, i.e. world_size x block r's share of the one-process gradient, while parts
computed on gathered rows (heads, discriminators) get the whole gradient on every rank;
`average_gradients` averages over the ranks, as DistributedDataParallel does, which gives
the one-process gradient in both cases. DDP itself does not fit: it wants one forward
per module per backward, and a step here runs the target encoder on labelled and
unlabelled rows, and VAT's power iteration takes its own `autograd.grad`.

In one process every helper is the identity or does nothing, so that path is
bit-identical to training without this module.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Callable, Iterable, Iterator
from typing import Any

import torch
import torch.distributed as dist
from torch.utils.data import Dataset, DistributedSampler


def launched() -> bool:
    """Started by torchrun (or another launcher that sets WORLD_SIZE > 1)."""
    return dist.is_torchelastic_launched() or int(os.environ.get("WORLD_SIZE", "1")) > 1


def world_size() -> int:
    return dist.get_world_size() if dist.is_initialized() else 1


def rank() -> int:
    return dist.get_rank() if dist.is_initialized() else 0


def is_main() -> bool:
    """Rank 0, the one that writes files and draws progress bars (also in one process)."""
    return rank() == 0


@contextlib.contextmanager
def process_group(device: str = "cpu") -> Iterator[None]:
    """Join the job torchrun launched this process in (nccl for a CUDA device, else gloo)
    and leave it at the end; outside torchrun, or already joined, nothing."""
    if dist.is_initialized() or not launched():
        yield
        return
    cuda = torch.device(device).type == "cuda"
    if cuda:
        torch.cuda.set_device(int(os.environ.get("LOCAL_RANK", "0")))  # "cuda" then means this rank's GPU
    dist.init_process_group("nccl" if cuda else "gloo")
    try:
        yield
    finally:
        dist.destroy_process_group()


def block_sizes(n: int) -> list[int]:
    """Rows of a global batch of n per rank, contiguous in rank order (the first n % world hold one more)."""
    q, r = divmod(n, world_size())
    return [q + (i < r) for i in range(world_size())]


def block(n: int) -> slice:
    """This rank's rows of a global batch of n rows."""
    sizes = block_sizes(n)
    start = sum(sizes[: rank()])
    return slice(start, start + sizes[rank()])


def spread(fn: Callable[[torch.Tensor], Any], x: torch.Tensor) -> Any:
    """fn(x) for a global batch x (its outputs: a tensor or a tuple of them), each rank
    computing only its block's rows; gradients reach every rank's block."""
    if world_size() == 1:
        return fn(x)
    out = fn(x[block(len(x))])
    parts = out if isinstance(out, tuple) else (out,)
    # one collective for all outputs (e.g. an autoencoder's features and reconstruction)
    widths = [math.prod(p.shape[1:]) for p in parts]
    whole = gather_rows(torch.cat([p.reshape(len(p), w) for p, w in zip(parts, widths, strict=True)], dim=1), len(x))
    gathered = tuple(w.reshape(len(x), *p.shape[1:]) for w, p in zip(whole.split(widths, dim=1), parts, strict=True))
    return gathered if isinstance(out, tuple) else gathered[0]


def gather_rows(x: torch.Tensor, n: int) -> torch.Tensor:
    """The rows of a global batch of n rows from every rank's block (`x` is this rank's), in order."""
    sizes = block_sizes(n)
    padded = torch.cat([x, x.new_zeros((sizes[0] - len(x), *x.shape[1:]))])  # all_gather wants equal shapes
    return torch.cat([part[:k] for part, k in zip(_Gather.apply(padded), sizes, strict=True)])


class _Gather(torch.autograd.Function):
    """all_gather whose backward sums the ranks' gradients of the gathered rows and keeps
    this rank's (a reduce-scatter; torch.distributed.nn's is deprecated in torch 2.13)."""

    @staticmethod
    def forward(ctx: Any, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        parts = [torch.empty_like(x) for _ in range(world_size())]
        dist.all_gather(parts, x.contiguous())
        return tuple(parts)

    @staticmethod
    def backward(ctx: Any, *grads: torch.Tensor) -> torch.Tensor:
        summed = torch.stack(grads)
        dist.all_reduce(summed)
        return summed[rank()]


def average_gradients(params: Iterable[torch.nn.Parameter]) -> None:
    """Replace each gradient by its mean over the ranks, in one all-reduce (see the module docstring)."""
    if world_size() == 1:
        return
    grads = [p.grad for p in params if p.grad is not None]
    flat = torch.cat([g.reshape(-1) for g in grads])
    dist.all_reduce(flat)
    flat /= world_size()
    offset = 0
    for g in grads:
        g.copy_(flat[offset : offset + g.numel()].view_as(g))
        offset += g.numel()


def all_mean(value: float) -> float:
    """The mean of `value` over the ranks: an epoch's losses, so that stopping decides alike everywhere."""
    if world_size() == 1:
        return value
    t = torch.tensor([value], dtype=torch.float64, device=_collective_device())
    dist.all_reduce(t)
    return float(t) / world_size()


def decode_sampler(dataset: Dataset) -> DistributedSampler | None:
    """This rank's share of a dataset's items, in order (None in one process). Uneven shares
    are padded with repeats so every rank takes as many batches; `union` drops them."""
    return DistributedSampler(dataset, shuffle=False) if world_size() > 1 else None


def union(part: dict[Any, Any]) -> dict[Any, Any]:
    """Every rank's entries of a dict merged, on every rank (what each decoded)."""
    if world_size() == 1:
        return part
    parts: list[Any] = [None] * world_size()
    dist.all_gather_object(parts, part)
    return {k: v for p in parts for k, v in p.items()}


@contextlib.contextmanager
def leader_first() -> Iterator[None]:
    """Run the block on each node's local rank 0 first, then on the other ranks: one writer
    of a cache folder per node, the others read what it wrote."""
    waits = world_size() > 1 and int(os.environ.get("LOCAL_RANK", "0")) != 0
    if waits:
        dist.barrier()
    yield
    if world_size() > 1 and not waits:
        dist.barrier()


def _collective_device() -> torch.device:
    return torch.device("cuda", torch.cuda.current_device()) if dist.get_backend() == "nccl" else torch.device("cpu")
