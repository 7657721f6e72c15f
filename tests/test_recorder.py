"""The recorder driven directly with fake sensors, writing real Zarr sessions."""

import errno
import time

import numpy as np
import pytest
import zarr

from capture_fakes import FakeSensor, fake_pair, fake_rig
from saeda_collect.capture import disk
from saeda_collect.capture.recorder import Recorder
from saeda_collect.errors import DiskError
from saeda_collect.session.reader import Session
from saeda_collect.session.verify import verify
from saeda_collect.session.writer import SessionWriter


def _record(tmp_path, sensors, duration_s, **kwargs):
    recorder = Recorder(sensors, tmp_path, rig=fake_rig(sensors), task="floor", label="tiles", duration_s=duration_s, **kwargs)
    return recorder.run()


def _kinds(events, sensor):
    return [e["kind"] for e in events if e["sensor"] == sensor]


@pytest.mark.slow
def test_unplug_and_reconnect_leave_a_gap_while_the_other_sensor_records(tmp_path):
    sensors = fake_pair(unplug_at_s=0.6, unplug_for_s=0.5)
    updates = []
    result = _record(tmp_path, sensors, 2.5, on_update=updates.append)
    assert result.stop_reason == "duration"
    assert verify(result.path) == []
    session = Session(result.path)
    assert session.status == "complete"
    assert _kinds(session.events, "radar") == ["unplug", "reconnect"]
    (gap,) = session.stats["radar"]["gaps"]
    # unplugged 0.6 s after start, for 0.5 s (bounds loose for a loaded machine)
    assert 0.55 < gap["start_s"] < 1.2 and gap["end_s"] - gap["start_s"] >= 0.45, gap
    radar_t = session.seconds("radar")
    assert not np.any((radar_t > gap["start_s"]) & (radar_t < gap["end_s"]))
    assert radar_t[-1] > 2.0  # it came back and recorded to the end
    lidar_t = session.seconds("lidar")
    # the lidar ran on through the radar's outage (bounds loose for a loaded machine)
    assert session.stats["lidar"]["gaps"] == [] and np.max(np.diff(lidar_t)) < 0.35
    assert session.n_frames("lidar") >= 17 * 2.5 * 0.8
    assert sensors["radar"].opens == 2
    assert any(not u.sensors["radar"].connected for u in updates)


@pytest.mark.slow
def test_a_sensor_that_does_not_come_back_is_lost_and_the_other_keeps_recording(tmp_path):
    sensors = fake_pair(unplug_at_s=0.4, unplug_for_s=60.0, reconnect_s=0.5)
    # Radar is lost at ~0.9 s (0.4 s + 0.5 s of retries); 2.5 s leaves the lidar a wide
    # margin to show it kept recording even when a loaded machine delays the start.
    result = _record(tmp_path, sensors, 2.5)
    session = Session(result.path)
    assert _kinds(session.events, "radar") == ["unplug", "lost"]
    (gap,) = session.stats["radar"]["gaps"]
    assert gap["end_s"] == pytest.approx(result.elapsed_s)  # open until the session ended
    (unplug,) = [e for e in session.events if e["sensor"] == "radar" and e["kind"] == "unplug"]
    # the fake unplugs 0.4 s after ITS start, which a loaded machine puts later in the session
    assert session.seconds("radar")[-1] <= unplug["t_s"] < 1.0
    assert session.seconds("lidar")[-1] > 2.0
    assert verify(result.path) == []


def test_a_full_queue_drops_and_counts_frames_instead_of_blocking(tmp_path, monkeypatch):
    real_add = SessionWriter.add

    def slow_add(self, sensor, frame):  # a disk far slower than the sensor
        time.sleep(0.002)
        real_add(self, sensor, frame)

    monkeypatch.setattr(SessionWriter, "add", slow_add)
    sensors = {"lidar": FakeSensor("lidar", 10, n_frames=400, throttle=False)}
    result = _record(tmp_path, sensors, 5.0, queue_s=0.3)
    stats = Session(result.path).stats["lidar"]
    assert result.stop_reason == "sensors_ended"
    assert stats["queue_drops"] > 0
    assert stats["frames"] + stats["queue_drops"] == 400
    assert verify(result.path) == []


@pytest.mark.slow
def test_device_drops_and_discarded_bytes_from_the_driver_are_stored(tmp_path):
    sensors = {"lidar": FakeSensor("lidar", 50, drops_every=5)}
    result = _record(tmp_path, sensors, 1.0)
    stats = Session(result.path).stats["lidar"]
    assert stats["device_drops"] >= 8
    assert stats["device_drops"] == sensors["lidar"].stats().device_drops
    assert stats["discarded_bytes"] == sensors["lidar"].stats().discarded_bytes == 7 * stats["device_drops"]


@pytest.mark.slow
def test_disk_full_mid_capture_stops_cleanly_with_what_was_written(tmp_path, monkeypatch):
    real_set = zarr.storage.LocalStore.set
    chunks = []

    async def set_until_full(self, key, value):
        if "/c/" in key:
            if len(chunks) >= 9:
                raise OSError(errno.ENOSPC, "No space left on device")
            chunks.append(key)
        await real_set(self, key, value)

    monkeypatch.setattr(zarr.storage.LocalStore, "set", set_until_full)
    result = _record(tmp_path, fake_pair(), 20.0)
    assert result.stop_reason == "disk_full" and result.elapsed_s < 10
    assert verify(result.path) == []
    session = Session(result.path)
    assert session.status == "complete"
    assert "disk_full" in [e["kind"] for e in session.events]
    # 9 chunk files = 3 whole flushes (frames, stamps, counter each); the 4th left nothing behind.
    radar, lidar = session.n_frames("radar"), session.n_frames("lidar")
    assert radar % 8 == 0 and lidar % 17 == 0 and radar // 8 + lidar // 17 == 3


def test_too_little_free_space_fails_before_capture(tmp_path, monkeypatch):
    monkeypatch.setattr(disk.shutil, "disk_usage", lambda p: type("U", (), {"free": 20 * 2**20})())
    sensors = {"lidar": FakeSensor("lidar", 17, (60, 160), "uint16")}  # 326 kB/s -> 5 min need ~107 MB
    with pytest.raises(DiskError, match="MiB free but 300 s"):
        _record(tmp_path / "out", sensors, 300.0)
    assert list((tmp_path / "out").iterdir()) == []
    assert sensors["lidar"].opens == 1  # opened to read its frame size, never started


def test_unwritable_out_folder_fails_before_any_sensor_opens(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    sensors = fake_pair()
    with pytest.raises(DiskError, match="not writable"):
        _record(blocker / "sessions", sensors, 1.0)
    assert sensors["radar"].opens == 0


@pytest.mark.slow
def test_request_stop_finishes_a_complete_session(tmp_path):
    sensors = fake_pair()
    recorder = Recorder(sensors, tmp_path, rig=fake_rig(sensors), task="floor", label="tiles", duration_s=None,
                        on_update=lambda s: s.elapsed_s > 0.7 and recorder.request_stop("SIGINT"))
    result = recorder.run()
    assert result.stop_reason == "SIGINT"
    session = Session(result.path)
    assert session.status == "complete" and session.events[-1]["detail"] == "SIGINT"
    assert session.n_frames("lidar") >= 10
    assert verify(result.path) == []


@pytest.mark.slow
def test_simulated_radar_unplug_leaves_a_gap_and_a_jump_in_its_counter(tmp_path):
    import dataclasses

    from saeda_collect.capture.run import simulated_capture_rig
    from saeda_collect.devices.registry import make_sensor

    rig = simulated_capture_rig("floor", "tiles")
    radar = rig.sensors["radar"]
    rig = dataclasses.replace(rig, sensors={**rig.sensors, "radar": dataclasses.replace(
        radar, options={**radar.options, "unplug_at_s": 0.5, "unplug_for_s": 0.6, "reconnect_s": 3.0})})
    sensors = {name: make_sensor(config) for name, config in rig.sensors.items()}
    result = Recorder(sensors, tmp_path, rig=rig, task="floor", label="tiles", duration_s=2.2).run()
    session = Session(result.path)
    assert _kinds(session.events, "radar") == ["unplug", "reconnect"] and _kinds(session.events, "lidar") == []
    (gap,) = session.stats["radar"]["gaps"]
    assert gap["end_s"] - gap["start_s"] >= 0.55
    assert np.max(np.diff(session.counter("radar"))) >= 4  # the frames lost in the outage
    assert session.seconds("lidar")[-1] > 2.0 and np.max(np.diff(session.seconds("lidar"))) < 0.35
    assert verify(result.path) == []
