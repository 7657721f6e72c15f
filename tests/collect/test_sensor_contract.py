"""One contract every driver keeps (devices/base.py), run against each of them: the
simulated lidar and radar, the HPS-3D driver on its emulator (a pseudo-terminal), the
Walabot driver on the fake SDK with the real API's shape, and the simulator's replay and
paced sensors (simulation/replay.py).

The recorder relies on exactly this: a constructor without I/O, `info()` after `open()`
that matches the frames, frames with non-decreasing host stamps and increasing counters,
`stop()` from another thread ending `frames()`, `close()` twice, and open again after close.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest
from capture_fakes import frames_after_stop_from_another_thread, take_then_stop

from saeda_collect.config import SensorConfig, rig_from_dict, simulated_rig
from saeda_collect.devices.base import Sensor
from saeda_collect.devices.hps3d.driver import HPS3DSensor
from saeda_collect.devices.hps3d.emulator import HPS3DEmulator
from saeda_collect.devices.registry import make_sensor
from saeda_collect.simulation.replay import PacedSensor, ReplaySensor

FAKE_WALABOT = Path(__file__).parent / "fake_walabot"
SMALL_ARENA = {"r": [10.0, 50.0, 5.0], "theta": [-10.0, 10.0, 10.0], "phi": [-20.0, 20.0, 10.0]}


@contextmanager
def simulated(name: str) -> Iterator[Callable[[], Sensor]]:
    base = simulated_rig(seed=1).sensors[name]
    yield lambda: make_sensor(SensorConfig(base.name, base.driver, 60.0, {**base.options, "realtime": False}))


@contextmanager
def hps3d(monkeypatch: pytest.MonkeyPatch) -> Iterator[Callable[[], Sensor]]:
    monkeypatch.setattr(HPS3DSensor, "STARTUP_DELAY_S", 0.05)
    with HPS3DEmulator(fps=60.0) as emulator:
        yield lambda: make_sensor(SensorConfig("lidar", "hps3d", 17, {"port": emulator.path}))


@contextmanager
def walabot(monkeypatch: pytest.MonkeyPatch) -> Iterator[Callable[[], Sensor]]:
    monkeypatch.syspath_prepend(str(FAKE_WALABOT))
    monkeypatch.delitem(sys.modules, "WalabotAPI", raising=False)
    importlib.import_module("WalabotAPI").reset()
    spec = {"driver": "walabot", "fps": 100, "profile": "sensor", "arena": SMALL_ARENA}
    try:
        yield lambda: make_sensor(rig_from_dict({"name": "t", "sensors": {"radar": spec}}, "<test>").sensors["radar"])
    finally:
        sys.modules.pop("WalabotAPI", None)


@contextmanager
def replayed(name: str) -> Iterator[Callable[[], Sensor]]:
    with simulated(name) as source:
        yield lambda: ReplaySensor.rendered_by(source(), 8, speed=1.0)


@contextmanager
def paced(name: str) -> Iterator[Callable[[], Sensor]]:
    with simulated(name) as source:
        yield lambda: PacedSensor(source(), speed=2.0)


DRIVERS = {
    "simulated-lidar": lambda mp: simulated("lidar"),
    "simulated-radar": lambda mp: simulated("radar"),
    "replay-of-simulated-radar": lambda mp: replayed("radar"),
    "paced-simulated-lidar": lambda mp: paced("lidar"),
    "hps3d-emulator": hps3d,
    "walabot-fake-sdk": walabot,
}


@pytest.fixture(params=sorted(DRIVERS))
def new_sensor(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> Iterator[Callable[[], Sensor]]:
    with DRIVERS[request.param](monkeypatch) as factory:
        yield factory


def test_frames_match_info_with_ordered_stamps_and_counters(new_sensor):
    sensor = new_sensor()  # the constructor does no I/O: nothing to open yet
    with sensor:
        info = sensor.info()
        sensor.start()
        frames = take_then_stop(sensor, 5)
    assert len(frames) == 5
    for frame in frames:
        assert frame.data.shape == tuple(info.shape) and frame.data.dtype == np.dtype(info.dtype)
    stamps, counters = [f.stamp_ns for f in frames], [f.counter for f in frames]
    assert stamps == sorted(stamps) and all(b > a for a, b in pairwise(counters))
    assert info.fps > 0 and info.stamp_point and info.modality in ("lidar", "radar") and info.units
    assert sensor.stats().crc_errors == 0


@pytest.mark.slow
def test_stop_from_another_thread_ends_frames_and_close_twice_then_open_again(new_sensor):
    sensor = new_sensor()
    sensor.open()
    sensor.start()
    frames_after_stop_from_another_thread(sensor, 3)  # fails if frames() runs on after stop() returned
    sensor.close()
    sensor.close()
    sensor.open()  # the same object opens again after close
    sensor.start()
    assert len(take_then_stop(sensor, 2)) == 2
    sensor.close()
