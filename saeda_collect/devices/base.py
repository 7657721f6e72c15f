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


# What the frame values mean; stored with the session so that readers need not guess from driver names.
SEMANTICS_FIELDS = ("modality", "units", "invalid_min")


@dataclass(frozen=True)
class SensorInfo:
    """What a driver reports about its sensor, stored in the session's `sensors` attributes.

    modality ("lidar" | "radar" | ...), units of the frame values ("mm", "power")
    and invalid_min (values >= it are invalid codes, e.g. the HPS-3D's >= 65300;
    None: every value is valid) say how to read the frames. A driver that leaves
    modality None declares none of the three, and readers derive them from the
    rig config, as for sessions recorded before (session/semantics.py).
    """

    model: str
    serial: str
    firmware: str
    shape: tuple[int, ...]
    dtype: str
    fps: float
    stamp_point: str  # which instant the host stamp marks, e.g. "header" or "after_trigger"
    modality: str | None = None
    units: str | None = None
    invalid_min: int | None = None

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["shape"] = list(self.shape)
        if self.modality is None:
            for key in SEMANTICS_FIELDS:
                del d[key]
        return d


@dataclass(frozen=True)
class StreamStats:
    """Counters a driver keeps while streaming (read by the recorder's display)."""

    device_drops: int = 0  # frames the device counter says were lost
    crc_errors: int = 0  # frames rejected by checksum or trailer
    discarded_bytes: int = 0  # bytes that formed no frame (noise, resyncs, rejected frames)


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
