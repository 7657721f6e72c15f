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
import sys
from collections.abc import Callable, Iterable, Iterator
from datetime import timedelta
from typing import Any

import torch
import torch.distributed as dist
from torch.utils.data import Dataset, DistributedSampler

from saeda_collect.errors import SaedaError, first_line

LAUNCH_VARIABLES = ("RANK", "WORLD_SIZE", "MASTER_ADDR", "MASTER_PORT")
# Ranks started together meet within seconds; a missing one, or one of another world size,
# must not hang the others. SAEDA_JOIN_TIMEOUT_S gives ranks that start slowly longer.
JOIN_TIMEOUT_S = 30.0
MESSAGE_CHARS = 200  # of a peer's error quoted in ours (gloo's run long)


def join_timeout_s() -> float:
    """Seconds every rank has to meet: SAEDA_JOIN_TIMEOUT_S, or JOIN_TIMEOUT_S."""
    value = os.environ.get("SAEDA_JOIN_TIMEOUT_S", "")
    try:
        seconds = float(value) if value else JOIN_TIMEOUT_S
    except ValueError:
        seconds = math.nan
    if not 0 < seconds < math.inf:
        raise DistributedError(f"SAEDA_JOIN_TIMEOUT_S={value!r}: must be a number of seconds above 0")
    return seconds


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


class DistributedError(SaedaError, RuntimeError):
    """The ranks of a job could not meet, or one of them stopped."""


@contextlib.contextmanager
def process_group(device: str = "cpu") -> Iterator[None]:
    """Join the job torchrun launched this process in (nccl for a CUDA device, else gloo)
    and leave it at the end; outside torchrun, or already joined, nothing. A rank that
    cannot meet its peers, or whose peer stopped, is one DistributedError line."""
    if dist.is_initialized() or not launched():
        yield
        return
    cuda = torch.device(device).type == "cuda"
    if cuda:
        torch.cuda.set_device(int(os.environ.get("LOCAL_RANK", "0")))  # "cuda" then means this rank's GPU
    backend = "nccl" if cuda else "gloo"
    if os.environ.get("TORCHELASTIC_USE_AGENT_STORE") == "True":  # torchrun's agent met the peers already
        dist.init_process_group(backend)
    else:
        rank_, size = _launch_variables()
        dist.init_process_group(backend, store=_meet_peers(rank_, size), rank=rank_, world_size=size)
    try:
        yield
    except RuntimeError as err:
        if isinstance(err, SaedaError) or not _from_a_peer(err):
            raise
        raise DistributedError(
            f"rank {rank()} of {world_size()}: another rank stopped ({first_line(err)[:MESSAGE_CHARS]}); "
            "nothing of this run was written, run the job again"
        ) from err
    finally:
        dist.destroy_process_group()


def _launch_variables() -> tuple[int, int]:
    """RANK and WORLD_SIZE of a job launched by hand (torchrun sets them and MASTER_ADDR/PORT)."""
    missing = [name for name in LAUNCH_VARIABLES if not os.environ.get(name)]
    if missing:
        raise DistributedError(
            f"WORLD_SIZE={os.environ.get('WORLD_SIZE')} asks for a job of several processes, but {', '.join(missing)} "
            'are not set; launch it with torchrun (`torchrun --nproc_per_node=N "$(command -v saeda)" train ...`), which sets them'
        )
    try:
        rank_, size = int(os.environ["RANK"]), int(os.environ["WORLD_SIZE"])
    except ValueError as err:
        raise DistributedError(f"RANK={os.environ['RANK']!r} and WORLD_SIZE={os.environ['WORLD_SIZE']!r} must be whole numbers") from err
    if not 0 <= rank_ < size:
        raise DistributedError(f"RANK={rank_} is not one of the {size} ranks of WORLD_SIZE={size}")
    return rank_, size


def _meet_peers(rank_: int, size: int) -> dist.TCPStore:
    """The job's store at MASTER_ADDR:MASTER_PORT (rank 0 holds it), once every rank has come
    and says the same WORLD_SIZE, within join_timeout_s(): init_process_group alone waited
    with no end for a peer never started, or one launched with another world size."""
    where, timeout_s = f"{os.environ['MASTER_ADDR']}:{os.environ['MASTER_PORT']}", join_timeout_s()
    try:
        with _native_logs_kept_out():
            store = dist.TCPStore(
                os.environ["MASTER_ADDR"],
                int(os.environ["MASTER_PORT"]),
                None,
                rank_ == 0,
                timeout=timedelta(seconds=timeout_s),
                wait_for_workers=False,
            )
            store.set(f"saeda/world_size/{rank_}", str(size))
            store.wait([f"saeda/world_size/{r}" for r in range(size)])
    except RuntimeError as err:  # torch's DistStoreError / DistNetworkError: a timeout or a refused connection
        raise DistributedError(
            f"rank {rank_} of WORLD_SIZE={size}: not every rank came to {where} within {timeout_s:g} s "
            f"({first_line(err)[:MESSAGE_CHARS]}); start every rank, each with the same WORLD_SIZE, MASTER_ADDR and MASTER_PORT"
        ) from err
    sizes = {r: store.get(f"saeda/world_size/{r}").decode() for r in range(size)}
    other = next((r for r, s in sizes.items() if s != str(size)), None)
    if other is not None:
        raise DistributedError(
            f"rank {rank_} has WORLD_SIZE={size} but rank {other} has {sizes[other]}; give every rank the same WORLD_SIZE"
        )
    return store


@contextlib.contextmanager
def _native_logs_kept_out() -> Iterator[None]:
    """The store's C++ code logs each retry and timeout to file descriptor 2 (with a C++
    backtrace); while peers are awaited those lines go nowhere, the error says what failed."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "wb") as sink:
            os.dup2(sink.fileno(), 2)
            yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def _from_a_peer(err: RuntimeError) -> bool:
    """A collective's failure because another rank went away (gloo's and NCCL's errors are
    plain RuntimeErrors naming their transport; torch's own are DistError)."""
    return isinstance(err, dist.DistError) or any(mark in str(err) for mark in ("gloo/transport", "NCCL", "ProcessGroup"))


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
