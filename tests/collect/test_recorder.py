"""The recorder driven directly with fake sensors, writing real Zarr sessions."""

import errno
import logging
import time

import numpy as np
import pytest
from capture_fakes import HANG_S, NOISE_PER_DROP, FakeSensor, StubbornSensor, fake_pair, fake_rig

from saeda_collect import outputs
from saeda_collect.capture.recorder import Recorder
from saeda_collect.errors import DiskError
from saeda_collect.records.session import Gap
from saeda_collect.session import chunks as session_chunks
from saeda_collect.session.reader import Session
from saeda_collect.session.verify import verify
from saeda_collect.session.writer import SessionWriter


def _record(tmp_path, sensors, duration_s, **kwargs):
    recorder = Recorder(sensors, tmp_path, rig=fake_rig(sensors), task="floor", label="tiles", duration_s=duration_s, **kwargs)
    return recorder.run()


def _kinds(events, sensor):
    return [e.kind for e in events if e.sensor == sensor]


def _recorded_through(session, sensor, gap):
    """`sensor` recorded every frame it was sent (its counter never skips), and went on
    recording between the gap's start and end (another sensor's outage)."""
    counter, t = session.counter(sensor), session.seconds(sensor)
    assert np.array_equal(counter, np.arange(counter[0], counter[0] + len(counter)))
    inside = np.count_nonzero((t > gap.start_s) & (t < gap.end_s))
    assert inside >= 2, (gap, inside)  # several per 0.1 s at 17 fps; none if it waited on the other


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
    (gap,) = session.stats("radar").gaps
    # The radar (8 fps) vanishes at frame 5, the first due 0.6 s into its stream, and reopens 0.5 s later.
    radar, radar_t = session.counter("radar"), session.seconds("radar")
    assert list(radar) == [0, 1, 2, 3, 4, *range(6, len(radar) + 1)] and len(radar) >= 7, radar
    assert radar_t[4] <= gap.start_s and gap.start_s >= 0.6 and gap.end_s <= radar_t[5], gap
    assert gap.end_s - gap.start_s >= 0.4, gap  # the gap spans the outage
    assert session.stats("lidar").gaps == ()
    _recorded_through(session, "lidar", gap)
    assert sensors["radar"].opens == 2
    assert any(not u.sensors["radar"].connected for u in updates)


@pytest.mark.slow
def test_a_sensor_that_does_not_come_back_is_lost_and_the_other_keeps_recording(tmp_path):
    sensors = fake_pair(unplug_at_s=0.4, unplug_for_s=60.0, reconnect_s=0.5)
    # The radar (8 fps) vanishes at frame 4, due 0.5 s in, and is lost after 0.5 s of
    # retries; the lidar has the rest of the 2.5 s to show it kept recording.
    result = _record(tmp_path, sensors, 2.5)
    session = Session(result.path)
    assert _kinds(session.events, "radar") == ["unplug", "lost"]
    (gap,) = session.stats("radar").gaps
    assert gap.end_s == pytest.approx(result.elapsed_s)  # open until the session ended
    unplug, lost = [e for e in session.events if e.sensor == "radar"]
    assert list(session.counter("radar")) == [0, 1, 2, 3]
    assert session.seconds("radar")[-1] <= unplug.t_s and unplug.t_s >= 0.4
    assert lost.t_s - unplug.t_s >= 0.5  # reconnect_s of retries came first
    _recorded_through(session, "lidar", Gap(start_s=lost.t_s, end_s=gap.end_s, reason="lost"))
    assert verify(result.path) == []


def test_a_full_queue_drops_and_counts_frames_instead_of_blocking(tmp_path, monkeypatch):
    real_add = SessionWriter.add

    def slow_add(self, sensor, frame):  # a disk far slower than the sensor
        time.sleep(0.002)
        real_add(self, sensor, frame)

    monkeypatch.setattr(SessionWriter, "add", slow_add)
    sensors = {"lidar": FakeSensor("lidar", 10, n_frames=400, throttle=False)}
    result = _record(tmp_path, sensors, 5.0, queue_s=0.3)
    stats = Session(result.path).stats("lidar")
    assert result.stop_reason == "sensors_ended"
    assert stats.queue_drops > 0
    assert stats.frames + stats.queue_drops == 400
    assert verify(result.path) == []


@pytest.mark.slow
def test_device_drops_and_discarded_bytes_from_the_driver_are_stored(tmp_path):
    sensors = {"lidar": FakeSensor("lidar", 50, drops_every=5)}
    result = _record(tmp_path, sensors, 1.0)
    session = Session(result.path)
    stats, counter = session.stats("lidar"), session.counter("lidar")
    never_sent = np.setdiff1d(np.arange(counter[-1] + 1), counter).size
    # Each counter value the device skipped is a drop; one more when the stream ended on a dropped frame.
    assert stats.queue_drops == 0 and 0 < never_sent <= stats.device_drops <= never_sent + 1
    assert stats.device_drops == sensors["lidar"].stats().device_drops
    assert stats.discarded_bytes == sensors["lidar"].stats().discarded_bytes == NOISE_PER_DROP * stats.device_drops


@pytest.mark.slow
def test_disk_full_mid_capture_stops_cleanly_with_what_was_written(tmp_path, monkeypatch):
    real_write = session_chunks.write_file
    chunks = []

    def write_until_full(path, data):
        if "/c/" in str(path):
            if len(chunks) >= 9:
                raise OSError(errno.ENOSPC, "No space left on device")
            chunks.append(path)
        real_write(path, data)

    monkeypatch.setattr(session_chunks, "write_file", write_until_full)
    result = _record(tmp_path, fake_pair(), 20.0)
    assert result.stop_reason == "disk_full" and result.elapsed_s < 20.0  # at the full disk (~5 s in), not at the end
    assert verify(result.path) == []
    session = Session(result.path)
    assert session.status == "complete"
    assert "disk_full" in [e.kind for e in session.events]
    # 9 chunk files = 3 whole flushes (frames, stamps, counter each); the 4th left nothing behind.
    radar, lidar = session.n_frames("radar"), session.n_frames("lidar")
    assert radar % 8 == 0 and lidar % 17 == 0 and radar // 8 + lidar // 17 == 3


def test_too_little_free_space_fails_before_capture(tmp_path, monkeypatch):
    monkeypatch.setattr(outputs.shutil, "disk_usage", lambda p: type("U", (), {"free": 20 * 2**20})())
    sensors = {"lidar": FakeSensor("lidar", 17, (60, 160), "uint16")}  # 326 kB/s -> 5 min need ~107 MB
    with pytest.raises(DiskError, match="300 s of capture needs up to 1.*MB free"):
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


def test_a_sensor_whose_stop_and_close_fail_leaves_events_and_does_not_keep_the_other_running(tmp_path):
    sensors = {"radar": StubbornSensor("radar", 8, (5, 7), "uint8"), "lidar": FakeSensor("lidar", 17, (6, 16), "uint16")}
    result = _record(tmp_path, sensors, 0.5)
    assert result.stop_reason == "duration" and verify(result.path) == []
    session = Session(result.path)
    assert session.status == "complete" and session.n_frames("lidar") > 0
    failed = {e.kind: e.detail for e in session.events if e.sensor == "radar"}
    assert failed == {
        "stop_failed": "DeviceError: radar: stop not acknowledged (device busy)",
        "close_failed": "DeviceError: radar: port already closed",
    }


def test_a_stop_that_fails_before_the_session_exists_is_logged(tmp_path, monkeypatch, caplog):
    monkeypatch.setattr(outputs.shutil, "disk_usage", lambda p: type("U", (), {"free": 0})())
    sensors = {"radar": StubbornSensor("radar", 8, (5, 7), "uint8")}
    with caplog.at_level(logging.WARNING), pytest.raises(DiskError, match="MB free"):
        _record(tmp_path / "out", sensors, 60.0)
    assert [r.getMessage() for r in caplog.records] == [
        "radar: stop_failed (DeviceError: radar: stop not acknowledged (device busy))",
        "radar: close_failed (DeviceError: radar: port already closed)",
    ]


@pytest.mark.slow
def test_request_stop_finishes_a_complete_session(tmp_path):
    sensors = fake_pair()
    recorder = Recorder(
        sensors,
        tmp_path,
        rig=fake_rig(sensors),
        task="floor",
        label="tiles",
        duration_s=None,
        on_update=lambda s: (s.sensors["lidar"].frames >= 10 or s.elapsed_s > HANG_S) and recorder.request_stop("SIGINT"),
    )
    result = recorder.run()
    assert result.stop_reason == "SIGINT"
    session = Session(result.path)
    assert session.status == "complete" and session.events[-1].detail == "SIGINT"
    assert session.n_frames("lidar") >= 10
    assert verify(result.path) == []


@pytest.mark.slow
def test_simulated_radar_unplug_leaves_a_gap_and_a_jump_in_its_counter(tmp_path):
    import dataclasses

    from saeda_collect.capture.run import simulated_capture_rig
    from saeda_collect.devices.registry import make_sensor

    rig = simulated_capture_rig("floor", "tiles")
    radar = rig.sensors["radar"]
    rig = dataclasses.replace(
        rig,
        sensors={
            **rig.sensors,
            "radar": dataclasses.replace(radar, options={**radar.options, "unplug_at_s": 0.5, "unplug_for_s": 0.6, "reconnect_s": 3.0}),
        },
    )
    sensors = {name: make_sensor(config) for name, config in rig.sensors.items()}
    result = Recorder(sensors, tmp_path, rig=rig, task="floor", label="tiles", duration_s=2.2).run()
    session = Session(result.path)
    assert _kinds(session.events, "radar") == ["unplug", "reconnect"] and _kinds(session.events, "lidar") == []
    (gap,) = session.stats("radar").gaps
    assert gap.end_s - gap.start_s >= 0.5  # the gap spans the 0.6 s outage
    assert np.max(np.diff(session.counter("radar"))) >= 4  # the frames lost in the outage
    _recorded_through(session, "lidar", gap)
    assert verify(result.path) == []
