"""Sensor semantics (modality, units, invalid codes): recorded by every driver, derived for older sessions."""

import dataclasses

import numpy as np
import pytest
import zarr
from session_clock import backdated_start

from saeda_collect.config import SensorConfig, simulated_rig
from saeda_collect.dataset import add_sessions, init_dataset, open_version, tag_version
from saeda_collect.devices.base import Frame, SensorInfo
from saeda_collect.devices.hps3d.driver import HPS3DSensor
from saeda_collect.devices.hps3d.protocol import INVALID_MIN
from saeda_collect.devices.walabot.driver import WalabotSensor
from saeda_collect.devices.walabot.facts import DEFAULT_ARENA
from saeda_collect.errors import SessionError
from saeda_collect.records.session import SensorRecord
from saeda_collect.session.catalog import describe
from saeda_collect.session.reader import Session
from saeda_collect.session.writer import SessionWriter
from saeda_collect.simulation.sensor import SimulatedSensor
from saeda_collect.validation import schema_version

LIDAR = SensorInfo("sim", "0", "0", (4, 6), "uint16", 17.0, "header", modality="lidar", units="mm", invalid_min=INVALID_MIN)
RADAR = SensorInfo("sim", "0", "0", (3, 5), "uint8", 8.0, "after_trigger", modality="radar", units="power", invalid_min=None)


def _session(out, sensors=None, seconds=10):
    """`seconds` of frames; lidar rows 0 hold invalid codes (left out of statistics)."""
    sensors = sensors or {"lidar": LIDAR, "radar": RADAR}
    writer = SessionWriter(out, rig=simulated_rig(), sensors=sensors, task="floor", label="tiles")
    t0 = backdated_start(writer, seconds)
    for name, info in sensors.items():
        for i in range(int(info.fps * seconds)):
            data = np.full(info.shape, 100 + i % 50, dtype=info.dtype)
            if info.dtype == "uint16":
                data[0] = 65300
            writer.add(name, Frame(data, t0 + int(i * 1e9 / info.fps), i))
    return writer.close()


def _semantics(info: SensorRecord):
    """What the old SensorSemantics held: modality, units, dtype, invalid_min."""
    return (info.modality, info.units, info.dtype, info.invalid_min)


def _to_old_format(path):
    """Rewrite a session's attributes as schema 1.0 wrote them: no sensor semantics."""
    root = zarr.open_group(zarr.storage.LocalStore(path), mode="r+")
    attrs = dict(root.attrs)
    attrs["schema_version"] = "1.0"
    for info in attrs["sensors"].values():
        for key in ("modality", "units", "invalid_min"):
            info.pop(key)
    root.attrs.put(attrs)


def test_every_driver_declares_its_semantics():
    hps = HPS3DSensor(SensorConfig("depth", "hps3d", 17, {"port": "/dev/null"})).info()
    walabot = WalabotSensor(SensorConfig("rf", "walabot", 8, {"profile": "sensor", "arena": DEFAULT_ARENA})).info()
    assert (hps.modality, hps.units, hps.invalid_min) == ("lidar", "mm", INVALID_MIN)
    assert (walabot.modality, walabot.units, walabot.invalid_min) == ("radar", "power", None)
    rig = simulated_rig()
    lidar, radar = (SimulatedSensor(rig.sensors[n]).info() for n in ("lidar", "radar"))
    assert (lidar.modality, lidar.units, lidar.invalid_min, lidar.dtype) == ("lidar", "mm", INVALID_MIN, "uint16")
    assert (radar.modality, radar.units, radar.invalid_min, radar.dtype) == ("radar", "power", None, "uint8")


def test_recorded_semantics_are_read_back(tmp_path):
    session = Session(_session(tmp_path, {"depth": LIDAR, "rf": RADAR}))
    assert session.record.schema_version == schema_version("session") == "1.3"
    assert session.info("depth").to_json()["invalid_min"] == INVALID_MIN and session.info("rf").to_json()["invalid_min"] is None
    assert session.info("depth").declared and session.info("rf").declared
    assert _semantics(session.info("depth")) == ("lidar", "mm", "uint16", INVALID_MIN)
    assert _semantics(session.info("rf")) == ("radar", "power", "uint8", None)
    info = describe(session.path)["sensors"]["depth"]
    assert (info["modality"], info["units"], info["invalid_min"]) == ("lidar", "mm", INVALID_MIN)


@pytest.mark.slow
def test_a_session_in_the_old_format_still_reads_and_its_semantics_are_derived(tmp_path):
    path = _session(tmp_path, seconds=30)  # long enough for train blocks of its own
    _to_old_format(path)
    session = Session(path)
    assert session.record.schema_version == "1.0" and "modality" not in session.info("lidar").to_json()
    assert not session.info("lidar").declared
    assert _semantics(session.info("lidar")) == ("lidar", "mm", "uint16", INVALID_MIN)
    assert _semantics(session.info("radar")) == ("radar", "power", "uint8", None)
    assert describe(path)["label"] == "tiles"

    ds = tmp_path / "ds"
    init_dataset(ds, "floor")
    add_sessions(ds, [path])
    tag_version(ds, "1.0.0", "old session")
    stats = open_version(f"{ds}@1.0.0").stats
    assert stats["lidar"].n_invalid > 0 and stats["lidar"].max < INVALID_MIN
    assert stats["radar"].n_invalid == 0


@pytest.mark.parametrize(
    ("rig_sensor", "expected"),
    [
        ({"driver": "hps3d"}, ("lidar", "mm", INVALID_MIN)),
        ({"driver": "simulated", "modality": "lidar"}, ("lidar", "mm", INVALID_MIN)),
        ({"driver": "walabot"}, ("radar", "power", None)),
        ({"driver": "simulated", "modality": "radar"}, ("radar", "power", None)),
        ({"driver": "simulated"}, ("thermal", "unknown", None)),
        (None, ("thermal", "unknown", None)),
    ],
)
def test_derived_semantics_follow_the_rig_config(rig_sensor, expected):
    doc = dataclasses.replace(RADAR, modality=None).to_dict()
    info = SensorRecord.from_json(doc, rig_sensor or {}, name="thermal")
    assert _semantics(info) == (expected[0], expected[1], "uint8", expected[2])
    assert not info.declared and info.to_json() == doc  # derived semantics are never written back


def test_a_sensor_that_declares_nothing_stores_no_semantics_and_an_unknown_sensor_is_named(tmp_path):
    undeclared_info = SensorInfo("sim", "0", "0", (2, 2), "uint8", 8.0, "arrival")
    undeclared = undeclared_info.to_dict()
    assert not {"modality", "units", "invalid_min"} & set(undeclared)
    session = Session(_session(tmp_path, {"radar": undeclared_info}, seconds=1))
    assert not {"modality", "units", "invalid_min"} & set(session.info("radar").to_json())
    with pytest.raises(SessionError, match="no sensor 'sonar'; sensors: radar"):
        session.info("sonar")
