"""What every reader sees of a session, wherever it is stored.

A session folder (`reader.Session`) and a session inside a dataset version
(`dataset.reader.DatasetSession`) differ only in where the attributes and the arrays
come from; both subclass `SessionView`, which derives every accessor from `record`
and `array(sensor, name)`. Windows, the review and training read any of them.
"""

from __future__ import annotations

from functools import cached_property
from typing import Any

import numpy as np
import zarr

from saeda_collect.errors import SessionError
from saeda_collect.records.session import SensorRecord, SensorStats, SessionEvent, SessionRecord
from saeda_collect.session import layout
from saeda_collect.session.nodes import read_rows


class SessionView:
    """A session, read only: subclasses set `record` and `path` and implement `array`."""

    record: SessionRecord
    path: Any  # the folder, or "DATASET@VERSION#SESSION" for a session in a dataset

    def array(self, sensor: str, name: str) -> zarr.Array[Any]:
        """One of the sensor's arrays by layout name (frames, stamps_ns, counter)."""
        raise NotImplementedError

    @property
    def session_id(self) -> str:
        return self.record.session_id

    @property
    def status(self) -> str:
        return self.record.status

    @property
    def task(self) -> str:
        return self.record.task

    @property
    def label(self) -> str | None:
        """The label given at capture; None for a session captured --unlabelled."""
        return self.record.label

    @property
    def sensors(self) -> list[str]:
        return sorted(self.record.sensors)

    @property
    def start_ns(self) -> int:
        return self.record.clock.start_monotonic_ns

    def info(self, sensor: str) -> SensorRecord:
        """What the sensor is and how to read its frames."""
        return self.record.sensor(sensor, SessionError)

    def stats(self, sensor: str) -> SensorStats:
        return self.record.sensor_stats(sensor)

    @property
    def events(self) -> tuple[SessionEvent, ...]:
        return self.record.events

    def fps(self, sensor: str) -> float:
        return self.info(sensor).fps

    def frames(self, sensor: str) -> zarr.Array[Any]:
        """The (N, *shape) frame array, read lazily (slice it to load)."""
        return self.array(sensor, layout.FRAMES)

    @cached_property
    def _stamps(self) -> dict[str, np.ndarray]:
        return {s: read_rows(self.array(s, layout.STAMPS)) for s in self.sensors}

    def stamps_ns(self, sensor: str) -> np.ndarray:
        return self._stamps[sensor]

    def seconds(self, sensor: str, frames: int | None = None) -> np.ndarray:
        """Frame arrival times in seconds from the session's start: of every frame, or of the
        first `frames` only, read alone (a killed capture's arrays claim more than its disk holds)."""
        stamps = self._stamps[sensor] if frames is None else read_rows(self.array(sensor, layout.STAMPS), stop=frames)
        return (stamps - self.start_ns) / 1e9

    def counter(self, sensor: str) -> np.ndarray:
        return read_rows(self.array(sensor, layout.COUNTER))

    def n_frames(self, sensor: str) -> int:
        return self.array(sensor, layout.STAMPS).shape[0]
