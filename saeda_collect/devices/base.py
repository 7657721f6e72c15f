"""The one sensor interface every driver implements.

A driver's constructor does no I/O. `open()` connects and configures, `start()`
begins streaming, `frames()` yields `Frame`s until `stop()` is called (from any
thread) or the device fails, `close()` releases everything and is safe to call
twice. Drivers never record: the recorder owns threads, queues and disk.
"""

from __future__ import annotations

import abc
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from saeda_collect.config import SensorConfig


@dataclass(frozen=True)
class Frame:
    """One frame as it arrived.

    data: the raw array in the device's units and dtype (HPS-3D: uint16 mm with
    its invalid-pixel codes; Walabot: uint8 power image).
    stamp_ns: host `time.monotonic_ns()` at arrival (see SensorInfo.stamp_point).
    counter: the device's own frame counter (HPS frame_cnt, Walabot trigger count).
    """

    data: np.ndarray
    stamp_ns: int
    counter: int


@dataclass(frozen=True)
class SensorInfo:
    model: str
    serial: str
    firmware: str
    shape: tuple[int, ...]
    dtype: str
    fps: float
    stamp_point: str  # which instant the host stamp marks, e.g. "header" or "after_trigger"

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["shape"] = list(self.shape)
        return d


@dataclass(frozen=True)
class StreamStats:
    """Counters a driver keeps while streaming (read by the recorder's display)."""

    device_drops: int = 0  # frames the device counter says were lost
    crc_errors: int = 0  # frames rejected by checksum or trailer


class Sensor(abc.ABC):
    """Base class of every driver (see module docstring for the life cycle)."""

    def __init__(self, config: SensorConfig) -> None:
        self.config = config

    @abc.abstractmethod
    def open(self) -> None: ...

    @abc.abstractmethod
    def start(self) -> None: ...

    @abc.abstractmethod
    def frames(self) -> Iterator[Frame]: ...

    @abc.abstractmethod
    def stop(self) -> None: ...

    @abc.abstractmethod
    def close(self) -> None: ...

    @abc.abstractmethod
    def info(self) -> SensorInfo: ...

    def stats(self) -> StreamStats:
        return StreamStats()

    def __enter__(self) -> Sensor:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
