"""Typed settings: one frozen dataclass per method, checked when it is made.

A method is built from keywords (`SAEDA(beta=0.5, seed=1)`); they become its
`settings`, an instance of the method's `settings_type` (`SAEDASettings` here). A
checkpoint stores `settings.to_dict()` and is rebuilt from it, so an unknown name, a
value of the wrong type or one out of range is refused by name wherever it came from:
a Python call, `--param`, a crafted checkpoint. Every error message starts with the
setting's name (a checkpoint's loader puts "config." in front).

Settings hold plain JSON values only (str, int, float, bool): a subclass adds its
fields with defaults and extends `check` for their ranges.
"""

import dataclasses
import typing
from collections.abc import Collection
from dataclasses import dataclass
from typing import Any, Self

import torch

from saeda_collect.records.fields import is_a
from saeda_model.methods.checks import ModelError
from saeda_model.methods.label_encoding import PROBLEMS
from saeda_model.nets import BOTTLENECK_ACTIVATIONS
from saeda_model.training import TrainConfig

# Bounds on sizes that cost memory or threads: a crafted bottleneck of 2e8 units asked
# for 153.6 GB, and n_threads=10**6 crashed the process (torch.set_num_threads).
MAX_BOTTLENECK = 1 << 16
MAX_THREADS = 256
# The fields of TrainConfig that every method's loop takes from its settings.
LOOP_FIELDS = ("batch_size", "max_epochs", "patience", "min_delta", "val_fraction")


@dataclass(frozen=True)
class MethodSettings:
    """What every method is built with: the problem, the nets' bottleneck, the loop, the device."""

    # The problem, "classification" or "regression" (the keyword is the API's, and a
    # checkpoint's config key; the lab's task, floor or sandpaper, is the dataset's).
    task: str = "classification"
    bottleneck: int = 100
    bottleneck_activation: str = "relu"
    seed: int = 0
    lr: float = 1e-3
    batch_size: int = 32
    max_epochs: int = 200
    patience: int = 15
    min_delta: float = 1e-4
    val_fraction: float = 0.15
    # "quantile" (1st-99th percentile per channel): radar windows carry rare bright
    # bins that, with "minmax", squeeze the rest into a sliver of [0, 1] (docs/decisions.md, D-04).
    scaling: str = "quantile"
    device: str = "cpu"
    n_threads: int = 1

    @classmethod
    def build(cls, method: str, values: dict[str, Any]) -> Self:
        """The settings of `method` from keywords; an unknown keyword is a ModelError naming it."""
        known = cls.names()
        for name in values:
            if name not in known:
                raise ModelError(f"{name}: not a setting of {method} (its settings: {', '.join(known)})")
        return cls(**values)

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    def __post_init__(self) -> None:
        for name, kind in kinds(type(self)).items():
            value = getattr(self, name)
            if not is_a(value, kind):
                raise ModelError(f"{name}={value!r}: expected {kind.__name__}")
            if kind is float:  # an int given for a float is stored as the float it means
                object.__setattr__(self, name, float(value))
        self.check()

    def check(self) -> None:
        """Refuse values out of range; a subclass checks its own fields, then calls this."""
        if self.task not in PROBLEMS:
            raise ModelError(f"task={self.task!r}: use one of {', '.join(PROBLEMS)}")
        one_of("bottleneck_activation", self.bottleneck_activation, BOTTLENECK_ACTIVATIONS)
        within("bottleneck", self.bottleneck, 1, MAX_BOTTLENECK)
        within("n_threads", self.n_threads, 1, MAX_THREADS)
        try:
            torch.device(self.device)
        except RuntimeError as err:
            raise ModelError(f"device={self.device!r}: not a torch device (e.g. 'cpu', 'cuda:0')") from err
        self.loop()  # the loop's own checks, now rather than mid-fit

    def loop(self, lr: float | None = None, **overrides: Any) -> TrainConfig:
        """The training loop's settings, with a stage's own lr or TrainConfig overrides."""
        values = {k: getattr(self, k) for k in LOOP_FIELDS} | {"lr": self.lr if lr is None else lr} | overrides
        try:
            return TrainConfig(**values)
        except ValueError as e:
            raise ModelError(str(e)) from e

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


_KINDS: dict[
    type[MethodSettings], dict[str, type]
] = {}  # resolved once per class (functools.cache's Hashable type refuses a frozen dataclass's class)


def kinds(cls: type[MethodSettings]) -> dict[str, type]:
    """Setting name -> its type, resolved (a method's module may use string annotations)."""
    if cls not in _KINDS:
        _KINDS[cls] = typing.get_type_hints(cls)
    return _KINDS[cls]


def one_of(name: str, value: str, allowed: Collection[str]) -> None:
    if value not in allowed:
        raise ModelError(f"{name}={value!r}: use one of {', '.join(allowed)}")


def within(name: str, value: float, low: float, high: float | None = None) -> None:
    """low <= value (<= high, when given), else a ModelError naming the setting."""
    if value < low or (high is not None and value > high):
        raise ModelError(f"{name}={value}: must be >= {low}" + ("" if high is None else f" and <= {high}"))


def above(name: str, value: float, low: float) -> None:
    if value <= low:
        raise ModelError(f"{name}={value}: must be > {low}")
