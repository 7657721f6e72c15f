"""HPS3DSensor against the pty emulator: start-up, streaming, faults, exit paths, unplug."""

from __future__ import annotations

import json
import os
import threading
import time
from collections.abc import Callable, Iterator
from itertools import islice
from pathlib import Path

import numpy as np
import pytest
from capture_fakes import frames_after_stop_from_another_thread

from saeda_collect.config import SensorConfig, load_rig
from saeda_collect.devices.base import Frame
from saeda_collect.devices.hps3d import protocol as p
from saeda_collect.devices.hps3d.driver import HPS3DSensor
from saeda_collect.devices.hps3d.emulator import HPS3DEmulator
from saeda_collect.devices.registry import make_sensor
from saeda_collect.errors import ConfigError, DeviceNotFoundError, DeviceTimeoutError

FPS = 60.0  # faster than the rig's 17 so the suite stays quick
# Room for the frames of a test thread a loaded host stalls for seconds: the emulator then
# drops none, so the tests' exact counts see only the losses they inject.
BACKLOG_FRAMES = int(FPS * 5)
IDLE = p.Command(p.CMD_RUN_MODE, 0, p.WRITE, bytes([p.RUN_IDLE]))


@pytest.fixture(autouse=True)
def short_startup(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(HPS3DSensor, "STARTUP_DELAY_S", 0.05)


@pytest.fixture
def emu() -> Iterator[HPS3DEmulator]:
    with HPS3DEmulator(fps=FPS, max_backlog_frames=BACKLOG_FRAMES) as e:
        yield e


def sensor(port: str, **options: object) -> HPS3DSensor:
    return HPS3DSensor(SensorConfig(name="lidar", driver="hps3d", fps=17, options={"port": port, **options}))


def take(frames: Iterator[Frame], n: int) -> list[Frame]:
    """The next n frames of one frames() generator (ending a generator sends idle)."""
    return list(islice(frames, n))


def wait_for(cond: Callable[[], bool], timeout: float = 10.0) -> bool:
    """Poll until cond() holds; the timeout only bounds a hang."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.01)
    return cond()


def test_constructor_does_no_io_and_port_is_required() -> None:
    sensor("/dev/does-not-exist")  # nothing opened yet, so nothing fails
    with pytest.raises(ConfigError, match="sensors.lidar.port"):
        HPS3DSensor(SensorConfig(name="lidar", driver="hps3d", fps=17))
    assert isinstance(make_sensor(SensorConfig("lidar", "hps3d", 17, {"port": "/dev/x"})), HPS3DSensor)


def rig_file(tmp_path: Path, port: str) -> Path:
    path = tmp_path / "rig.toml"
    path.write_text(f'name = "r"\n[sensors.lidar]\ndriver = "hps3d"\nfps = 17\nport = {json.dumps(port)}\n')
    return path


@pytest.mark.parametrize(
    "url",
    [
        "spy://loop://?file={log}",
        "SPY://loop://?file={log}",
        "socket://127.0.0.1:9",
        "rfc2217://127.0.0.1:9",
        "hwgrep://.*",
        "/dev/tty\x00{log}",
    ],
)
def test_port_urls_other_than_loop_are_refused(tmp_path: Path, url: str) -> None:
    """pyserial's spy:// handler writes to the file it names: such a port never reaches pyserial."""
    log = tmp_path / "victim.log"
    port = url.format(log=log)
    with pytest.raises(ConfigError, match=r"sensors\.lidar\.port: .* is not a serial device path") as err:
        sensor(port, timeout_s=0.2).open()
    assert "\n" not in str(err.value)
    with pytest.raises(ConfigError, match=r"rig\.toml: sensors\.lidar\.port: .* is not a serial device path"):
        load_rig(rig_file(tmp_path, port))
    assert not log.exists()


@pytest.mark.parametrize("port", ["/dev/ttyACM0", "/dev/ttyUSB0", "/dev/pts/3", "COM3", "\\\\.\\COM10", "loop://"])
def test_device_paths_and_loop_are_accepted(tmp_path: Path, port: str) -> None:
    assert load_rig(rig_file(tmp_path, port)).sensors["lidar"].get("port") == port
    assert sensor(port).port == port


def test_vendor_startup_order_and_info(emu: HPS3DEmulator) -> None:
    s = sensor(emu.path)
    s.open()
    assert emu.commands == [
        p.Command(p.CMD_RUN_MODE, p.BROADCAST, p.WRITE, bytes([p.RUN_IDLE])),
        p.Command(p.CMD_ADDRESS, p.BROADCAST, p.READ, b""),
        p.Command(p.CMD_VERSION, 0, p.READ, b""),
        p.Command(p.CMD_FACTORY_INFO, 0, p.READ, b""),
        p.Command(p.CMD_PACKET_TYPE, 0, p.WRITE, bytes([p.PACKET_FULL])),
    ]
    s.start()
    assert wait_for(lambda: emu.commands[-1] == p.Command(p.CMD_RUN_MODE, 0, p.WRITE, bytes([p.RUN_CONTINUOUS])))
    info = s.info()
    assert (info.model, info.serial, info.firmware) == ("HPS-3D160", "HPS3D160-EMU-0001", "1.7.2")
    assert (info.shape, info.dtype, info.fps, info.stamp_point) == ((60, 160), "uint16", 17, "header")
    s.close()


def test_frames_have_monotonic_stamps_and_counters(emu: HPS3DEmulator) -> None:
    before = time.monotonic_ns()  # no frame can arrive before the port is opened
    with sensor(emu.path) as s:
        s.start()
        frames = take(s.frames(), 8)
        after = time.monotonic_ns()
    stamps = [f.stamp_ns for f in frames]
    assert stamps == sorted(stamps) and len(set(stamps)) == 8
    assert before < stamps[0] and stamps[-1] <= after
    counters = [f.counter for f in frames]
    assert counters == list(range(counters[0], counters[0] + 8))
    assert all(f.data.shape == (60, 160) and f.data.dtype == np.uint16 for f in frames)
    assert s.stats().device_drops == 0 and s.stats().crc_errors == 0


def test_injected_faults_are_counted_exactly(emu: HPS3DEmulator) -> None:
    with sensor(emu.path) as s:
        s.start()
        stream = s.frames()
        frames = take(stream, 2)
        emu.inject("corrupt_crc", 2)
        emu.inject("truncate", 1)
        emu.inject("skip", 3)
        frames += take(stream, 4)
        stats = s.stats()
    assert emu.frames_dropped == 0
    # corrupt x2 and truncated x1 rejected (crc_errors); 3 counter values never sent
    # (device_drops): each loss counted once, and the counters show all six.
    assert (stats.crc_errors, stats.device_drops) == (3, 3)
    counters = [f.counter for f in frames]
    assert counters[-1] - counters[0] - (len(frames) - 1) == 6


def test_resync_after_mid_frame_start_and_garbage() -> None:
    with HPS3DEmulator(fps=FPS, start_mid_frame=True, max_backlog_frames=BACKLOG_FRAMES) as emu, sensor(emu.path) as s:
        emu.inject_garbage(5000, seed=3)
        s.start()
        stream = s.frames()
        frames = take(stream, 3)
        emu.inject_garbage(777, seed=4)
        frames += take(stream, 3)
        stats = s.stats()
    assert [f.counter for f in frames] == list(range(1, 7))  # frame 0 came as a tail only
    assert (stats.crc_errors, stats.device_drops) == (0, 0)
    assert s.stats().discarded_bytes >= 5000 + 777 + p.FULL_DEPTH_SIZE // 2


def test_idle_sent_on_stop_close_and_exception(emu: HPS3DEmulator) -> None:
    s = sensor(emu.path)
    s.open()
    s.start()
    with pytest.raises(RuntimeError):
        for _ in s.frames():
            raise RuntimeError("consumer failed")
    assert wait_for(lambda: emu.commands[-1] == IDLE and emu.mode == p.RUN_IDLE)
    s.start()
    stream = s.frames()
    take(stream, 1)
    n = len(emu.commands)
    s.stop()
    assert len(list(stream)) < 5  # frames() ends soon after stop()
    assert wait_for(lambda: IDLE in emu.commands[n:])
    s.start()
    n = len(emu.commands)
    s.close()
    s.close()  # idempotent
    assert wait_for(lambda: IDLE in emu.commands[n:] and emu.mode == p.RUN_IDLE)


def test_stop_from_another_thread_ends_frames(emu: HPS3DEmulator) -> None:
    with sensor(emu.path) as s:
        s.start()
        late = frames_after_stop_from_another_thread(s, 3)
    assert late < 5  # at most the packets of one read (64 KiB and a part left from the last: four)


def test_timeout_names_the_port(emu: HPS3DEmulator) -> None:
    with sensor(emu.path, timeout_s=0.3) as s:  # opened but never started: silence
        with pytest.raises(DeviceTimeoutError, match=emu.path):
            next(s.frames())
    assert wait_for(lambda: emu.commands[-1] == IDLE)


@pytest.mark.slow
@pytest.mark.timing
def test_bytes_without_a_valid_frame_time_out(emu: HPS3DEmulator) -> None:
    """timeout_s counts time without a valid frame: noise and corrupt frames time out as silence does."""
    with sensor(emu.path, timeout_s=0.5) as s:
        s.start()
        stream = s.frames()
        take(stream, 1)
        emu.inject("corrupt_crc", 10**6)  # every frame from now on fails its CRC
        emu.inject_garbage(20000, seed=5, with_headers=True)
        watchdog = threading.Timer(10.0, s.stop)  # ends frames() should the timeout never come
        watchdog.start()
        t0 = time.monotonic()
        try:
            with pytest.raises(DeviceTimeoutError, match="no valid frame .* bytes arrived"):
                take(stream, 1000)
        finally:
            watchdog.cancel()
        elapsed = time.monotonic() - t0
    assert elapsed < 4 * 0.5, f"timed out after {elapsed:.2f} s"  # not reset by the bytes that keep coming
    assert s.stats().discarded_bytes > 20000 and s.stats().crc_errors > 0


def test_open_silent_port_times_out() -> None:
    master, slave = os.openpty()
    try:
        with pytest.raises(DeviceTimeoutError, match=os.ttyname(slave)):
            sensor(os.ttyname(slave), timeout_s=0.3).open()
    finally:
        os.close(master)
        os.close(slave)


def test_missing_port_is_not_found() -> None:
    with pytest.raises(DeviceNotFoundError, match="/dev/no-such-hps3d"):
        sensor("/dev/no-such-hps3d").open()


def test_unplug_raises_not_found_and_reopen_after_replug(emu: HPS3DEmulator) -> None:
    s = sensor(emu.path)
    s.open()
    s.start()
    stream = s.frames()
    take(stream, 2)
    emu.unplug()
    with pytest.raises(DeviceNotFoundError, match=emu.path):
        for _ in stream:
            pass
    s.close()
    with pytest.raises(DeviceNotFoundError, match=emu.path):
        s.open()  # still unplugged: the port is gone
    emu.replug()
    s.open()
    s.start()
    frames = take(s.frames(), 3)
    s.close()
    assert len(frames) == 3 and s.stats().crc_errors == 0


def test_emulator_closes_cleanly_without_start() -> None:
    emu = HPS3DEmulator()
    emu.close()
    emu.close()


def test_close_then_open_again_on_the_same_object(emu: HPS3DEmulator) -> None:
    s = sensor(emu.path, timeout_s=0.3)
    s.open()
    s.close()
    s.open()  # a fresh start-up on the same object
    s.start()
    assert len(take(s.frames(), 2)) == 2
    s.close()
    assert sum(c == p.Command(p.CMD_PACKET_TYPE, 0, p.WRITE, b"\x00") for c in emu.commands) == 2
