"""Minibatch training loops shared by every method.

One loop: Adam over shuffled minibatches of row-aligned tensors, a held-out split
of the training rows, and stopping when the held-out loss has not improved by
`min_delta` for `patience` epochs (or at `max_epochs`). The best weights (lowest
held-out loss) are restored at the end. Design note: at the paper's lr 1e-4 the
autoencoders need many more steps than a fixed short schedule gives, so every
stage trains to convergence of a held-out loss. Under torchrun every rank runs this
loop on the same global minibatches and the methods' losses spread each forward over
the ranks (saeda_model.distributed).
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import torch
from torch import nn

from saeda_model.distributed import all_mean, average_gradients
from saeda_model.rows import ScaledRows, take


@dataclass(frozen=True)
class TrainConfig:
    lr: float = 1e-3
    batch_size: int = 32
    max_epochs: int = 200
    patience: int = 15
    min_delta: float = 1e-4
    val_fraction: float = 0.15  # share of the rows held out for stopping
    weight_decay: float = 0.0
    # An epoch is one pass over the rows, or at least `min_steps` steps where a pass is
    # fewer (the rows repeated), and patience and the cap count these epochs: however
    # small the data, a stage waits patience x min_steps steps for an improvement and may
    # take max_epochs x min_steps steps. Bounding the repeats (3 until 2026-12-18) made
    # small fits fast by stopping them before their plateau (docs/decisions.md, D-16).
    min_steps: int = 10

    def __post_init__(self) -> None:
        """Each refusal names the field, so a method's settings error says which one."""
        if self.lr <= 0:
            raise ValueError(f"lr={self.lr}: must be > 0")
        for name in ("batch_size", "max_epochs", "patience", "min_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}={getattr(self, name)}: must be >= 1")
        if not 0.0 <= self.val_fraction < 1.0:
            raise ValueError(f"val_fraction={self.val_fraction}: must be in [0, 1)")


class Progress(Protocol):
    """Called after every epoch: stage name, epoch (1-based), epoch cap, losses."""

    def __call__(self, stage: str, epoch: int, max_epochs: int, train_loss: float, val_loss: float) -> None: ...


# loss_fn(batch, training) -> scalar loss; `batch` holds one minibatch of every
# tensor given to `train`, `training` says whether it is a training step (so a
# closure can add terms drawn from elsewhere, e.g. unlabelled data).
LossFn = Callable[[tuple[torch.Tensor, ...], bool], torch.Tensor]


def split_indices(n: int, val_fraction: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Shuffled (train, held-out) row indices; the held-out part is empty for tiny n."""
    order = rng.permutation(n)
    n_val = int(round(n * val_fraction)) if n >= 10 else 0
    return np.sort(order[n_val:]), np.sort(order[:n_val])


def train(
    modules: Sequence[nn.Module],
    loss_fn: LossFn,
    tensors: Sequence[torch.Tensor | ScaledRows],
    cfg: TrainConfig,
    rng: np.random.Generator,
    *,
    stage: str = "train",
    progress: Progress | None = None,
    on_epoch: Callable[[int], None] | None = None,
    val_tensors: Sequence[torch.Tensor | ScaledRows] | None = None,
) -> dict[str, Any]:
    """Train the parameters of `modules` on row-aligned `tensors` (or `ScaledRows`, read
    a minibatch at a time); returns the history.

    The held-out rows are `val_tensors` if given, else a `cfg.val_fraction` split
    of `tensors`; with no held-out rows the training loss decides convergence.
    `on_epoch(epoch)` runs after each epoch's steps (a method's per-epoch state);
    `progress` is told the epoch's losses.
    History: {"train": [...], "val": [...], "epochs": n, "steps": optimiser steps,
    "best_epoch": k, "stopped": why}.
    """
    if val_tensors is None:
        tr, va = split_indices(len(tensors[0]), cfg.val_fraction, rng)
        val_tensors = [take(t, va) for t in tensors] if len(va) else None
        tensors = [take(t, tr) for t in tensors]
    params = [p for m in modules for p in m.parameters() if p.requires_grad]
    opt = torch.optim.Adam(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
    hist: dict[str, Any] = {"train": [], "val": [], "epochs": 0, "steps": 0, "best_epoch": 0, "stopped": "max_epochs"}
    best, best_state, waited = float("inf"), _snapshot(modules), 0
    for epoch in range(1, cfg.max_epochs + 1):
        train_loss, steps = _epoch(modules, loss_fn, tensors, cfg, opt, rng)
        hist["steps"] += steps
        if on_epoch is not None:
            on_epoch(epoch)
        val_loss = evaluate(modules, loss_fn, val_tensors, cfg.batch_size) if val_tensors else train_loss
        train_loss, val_loss = all_mean(train_loss), all_mean(val_loss)  # under torchrun every rank stops alike
        hist["train"].append(train_loss)
        hist["val"].append(val_loss)
        hist["epochs"] = epoch
        if progress is not None:
            progress(stage, epoch, cfg.max_epochs, train_loss, val_loss)
        if val_loss < best - cfg.min_delta:
            best, best_state, waited, hist["best_epoch"] = val_loss, _snapshot(modules), 0, epoch
        else:
            waited += 1
            if waited >= cfg.patience:
                hist["stopped"] = "converged"
                break
    _restore(modules, best_state)
    return hist


def _epoch(modules, loss_fn: LossFn, tensors, cfg: TrainConfig, opt: torch.optim.Optimizer, rng) -> tuple[float, int]:
    """One epoch (see TrainConfig.min_steps); returns the mean training loss and the steps taken."""
    for m in modules:
        m.train()
    n = len(tensors[0])
    size = min(cfg.batch_size, n)
    order = rng.permutation(n)
    while len(order) < cfg.min_steps * size:
        order = np.concatenate([order, rng.permutation(n)])
    order = torch.from_numpy(order)
    total = 0.0
    starts = range(0, len(order), size)
    for start in starts:
        idx = order[start : start + size]
        loss = loss_fn(tuple(t[idx] for t in tensors), True)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        average_gradients(p for group in opt.param_groups for p in group["params"])
        opt.step()
        total += float(loss.detach()) * len(idx)
    return total / len(order), len(starts)


@torch.no_grad()
def evaluate(modules: Sequence[nn.Module], loss_fn: LossFn, tensors: Sequence[torch.Tensor | ScaledRows], batch_size: int) -> float:
    """Mean per-row loss over `tensors` in eval mode, without gradients."""
    for m in modules:
        m.eval()
    n = len(tensors[0])
    total = 0.0
    for start in range(0, n, batch_size):
        batch = tuple(t[start : start + batch_size] for t in tensors)
        total += float(loss_fn(batch, False)) * len(batch[0])
    return total / n


def _snapshot(modules: Sequence[nn.Module]) -> list[dict[str, torch.Tensor]]:
    return [copy.deepcopy(m.state_dict()) for m in modules]


def _restore(modules: Sequence[nn.Module], states: list[dict[str, torch.Tensor]]) -> None:
    for m, s in zip(modules, states, strict=True):
        m.load_state_dict(s)


@torch.no_grad()
def batched(fn: Callable[[torch.Tensor], torch.Tensor], x: torch.Tensor | ScaledRows, batch_size: int = 256) -> torch.Tensor:
    """Apply `fn` to `x` in chunks without gradients (inference on many windows)."""
    if len(x) == 0:
        return fn(x[:])
    return torch.cat([fn(x[i : i + batch_size]) for i in range(0, len(x), batch_size)])
