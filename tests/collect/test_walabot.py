"""The Walabot driver against the fake vendor module in tests/collect/fake_walabot/."""

from __future__ import annotations

import importlib
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from capture_fakes import frames_after_stop_from_another_thread, stream_until_stopped, take_then_stop

from saeda_collect.config import rig_from_dict
from saeda_collect.devices.base import Frame
from saeda_collect.devices.registry import make_sensor
from saeda_collect.devices.walabot import sdk as walabot_sdk
from saeda_collect.devices.walabot.driver import QUEUE_SIZE, WalabotSensor
from saeda_collect.errors import ConfigError, DeviceError, DeviceNotFoundError, DeviceTimeoutError

FAKE_DIR = Path(__file__).parent / "fake_walabot"
SMALL_ARENA = {"r": [10.0, 50.0, 5.0], "theta": [-10.0, 10.0, 10.0], "phi": [-20.0, 20.0, 10.0]}  # 9 R, 3 theta, 5 phi bins
SHORT_RANGE_ARENA = {"x": [-3.0, 4.0, 0.5], "y": [-6.0, 4.0, 0.5], "z": [3.0, 8.0, 0.5]}  # 15 x 21 x 11


@pytest.fixture
def fake(monkeypatch):
    """The fake WalabotAPI importable by its real name, fresh for each test."""
    monkeypatch.syspath_prepend(str(FAKE_DIR))
    monkeypatch.delitem(sys.modules, "WalabotAPI", raising=False)
    module = importlib.import_module("WalabotAPI")
    module.reset()
    yield module
    sys.modules.pop("WalabotAPI", None)


def radar(**options) -> WalabotSensor:
    spec = {"driver": "walabot", "fps": 100, "profile": "sensor", "arena": SMALL_ARENA, **options}
    sensor = make_sensor(rig_from_dict({"name": "t", "sensors": {"radar": spec}}, "<test>").sensors["radar"])
    assert isinstance(sensor, WalabotSensor)
    return sensor


def names(fake) -> list[str]:
    return [name for name, _, _ in fake.CALLS]


def test_call_order_and_one_device_thread(fake):
    sensor = radar()
    sensor.open()
    sensor.start()
    frames = take_then_stop(sensor, 3)
    sensor.close()
    calls = names(fake)
    setup = [
        "Init",
        "Initialize",
        "GetInstrumentsList",
        "ConnectAny",
        "GetVersion",
        "SetProfile",
        "SetArenaR",
        "SetArenaTheta",
        "SetArenaPhi",
        "SetThreshold",
        "SetDynamicImageFilter",
        "Start",
        "StartCalibration",
    ]
    assert calls[: len(setup)] == setup
    calibration = ["GetStatus", "Trigger"] * fake.CALIBRATION_TRIGGERS + ["GetStatus"]
    assert calls[len(setup) : len(setup) + len(calibration)] == calibration
    scan = calls[len(setup) + len(calibration) : -3]
    assert scan[:6] == ["Trigger", "GetRawImageSlice"] * 3
    assert set(scan) <= {"Trigger", "GetRawImageSlice"}
    assert calls[-3:] == ["Stop", "Disconnect", "Clean"]
    threads = {thread for _, _, thread in fake.CALLS}
    assert threads == {"walabot-radar"} and threading.current_thread().name not in threads
    assert len(frames) == 3


def test_configuration_values_reach_the_sdk(fake):
    sensor = radar(threshold=30, filter="mti", profile="sensor_narrow")
    sensor.open()
    sensor.close()
    args = {name: a for name, a, _ in fake.CALLS}
    assert args["SetProfile"] == (fake.PROF_SENSOR_NARROW,)
    assert args["SetArenaR"] == (10.0, 50.0, 5.0) and args["SetArenaPhi"] == (-20.0, 20.0, 10.0)
    assert args["SetThreshold"] == (30.0,)
    assert args["SetDynamicImageFilter"] == (fake.FILTER_TYPE_MTI,)
    assert radar().options.threshold == 15.0 and radar().options.filter == "none"


def test_slice_frames_match_the_sdk_image(fake):
    sensor = radar()
    with sensor:
        sensor.start()
        frames = take_then_stop(sensor, 4)
    assert sensor.options.shape == (5, 9)
    for n, frame in enumerate(frames):
        assert frame.data.dtype == np.uint8 and frame.data.shape == (5, 9)
        expected = [[fake.pixel(0, i, j, n + 1) for j in range(9)] for i in range(5)]
        np.testing.assert_array_equal(frame.data, np.array(expected, dtype=np.uint8))
        assert frame.counter == n
    stamps = [f.stamp_ns for f in frames]
    assert stamps == sorted(stamps) and len(set(stamps)) == 4


def test_3d_short_range_image_uses_cartesian_arena(fake):
    sensor = radar(profile="short_range_imaging", arena=SHORT_RANGE_ARENA, image="3d")
    with sensor:
        sensor.start()
        (frame,) = take_then_stop(sensor, 1)
    assert frame.data.shape == (15, 21, 11) == sensor.info().shape
    assert frame.data[2, 3, 4] == fake.pixel(2, 3, 4, 1)
    calls = names(fake)
    assert "GetRawImage" in calls and "GetRawImageSlice" not in calls
    assert {"SetArenaX", "SetArenaY", "SetArenaZ"} <= set(calls) and "SetArenaR" not in calls
    assert dict((n, a) for n, a, _ in fake.CALLS)["SetProfile"] == (fake.PROF_SHORT_RANGE_IMAGING,)


def test_shape_disagreeing_with_sdk_is_a_device_error(fake):
    sensor = radar(shape=[5, 10])
    sensor.open()
    sensor.start()
    with pytest.raises(DeviceError, match=r"returned shape \(5, 9\).*gives \(5, 10\)"):
        take_then_stop(sensor, 1)
    sensor.close()
    assert names(fake)[-3:] == ["Stop", "Disconnect", "Clean"]


def test_unplug_mid_stream_then_reopen(fake):
    fake.UNPLUG_AFTER_TRIGGERS = 3
    sensor = radar()
    sensor.open()
    sensor.start()
    got = []
    with pytest.raises(DeviceNotFoundError, match="2c9c:1000"):
        for frame in sensor.frames():
            got.append(frame)
    assert len(got) == 3
    assert names(fake)[-3:] == ["Stop", "Disconnect", "Clean"]  # released on the failing path itself
    sensor.close()
    fake.UNPLUGGED, fake.UNPLUG_AFTER_TRIGGERS = False, None
    sensor.open()
    sensor.start()
    again = take_then_stop(sensor, 2)
    sensor.close()
    assert [f.counter for f in again] == [3, 4]  # the trigger count continues across the reopen
    assert names(fake).count("Init") == 2 and names(fake)[-3:] == ["Stop", "Disconnect", "Clean"]


def test_not_plugged_at_open(fake):
    fake.UNPLUGGED = True
    sensor = radar()
    with pytest.raises(DeviceNotFoundError, match=r"plug in the Walabot \(USB 2c9c:1000\)"):
        sensor.open()
    calls = names(fake)
    assert calls[-1] == "Clean" and "Disconnect" not in calls and "Start" not in calls
    sensor.close()  # nothing left to release


def test_sdk_missing_says_what_to_install(monkeypatch, tmp_path):
    monkeypatch.delitem(sys.modules, "WalabotAPI", raising=False)
    monkeypatch.setattr(walabot_sdk, "SDK_SEARCH_PATH", tmp_path)
    sensor = radar()
    with pytest.raises(DeviceNotFoundError) as caught:
        sensor.open()
    message = str(caught.value)
    assert "Walabot SDK package" in message and "/usr/share/walabot/python/" in message and str(tmp_path) in message
    assert "\n" not in message


def test_sdk_found_in_vendor_folder(monkeypatch):
    monkeypatch.delitem(sys.modules, "WalabotAPI", raising=False)
    monkeypatch.setattr(walabot_sdk, "SDK_SEARCH_PATH", FAKE_DIR)
    assert str(FAKE_DIR) not in sys.path
    try:
        sensor = radar()
        with sensor:
            sensor.start()
            assert len(take_then_stop(sensor, 2)) == 2
        assert sys.modules["WalabotAPI"].__file__ == str(FAKE_DIR / "WalabotAPI.py")
    finally:
        sys.modules.pop("WalabotAPI", None)


def test_library_missing(fake):
    fake.LIBRARY_PRESENT = False
    with pytest.raises(DeviceNotFoundError, match="libWalabotAPI.so.*install the Walabot SDK"):
        radar().open()


def test_older_sdk_without_initialize_and_clean(fake, monkeypatch):
    monkeypatch.delattr(fake, "Initialize")
    monkeypatch.delattr(fake, "Clean")
    sensor = radar()
    with sensor:
        sensor.start()
        take_then_stop(sensor, 1)
    calls = names(fake)
    assert calls[:2] == ["Init", "GetInstrumentsList"] and calls[-2:] == ["Stop", "Disconnect"]


def missed_slots(frames: list[Frame], fps: float) -> list[int]:
    """Per interval between frames, the whole frame periods missed in it (an interval of k periods misses k - 1)."""
    period_ns = (1.0 / fps) * 1e9  # as the driver computes it, so a boundary case rounds alike
    return [max(0, int(gap // period_ns) - 1) for gap in np.diff([f.stamp_ns for f in frames])]


@pytest.mark.timing
def test_paces_to_configured_fps(fake):
    sensor = radar(fps=20)  # the fake answers at once: without pacing 9 frames take ~1 ms
    with sensor:
        sensor.start()
        frames = stream_until_stopped(sensor, 9)
    gaps_s = np.diff([f.stamp_ns for f in frames[:9]]) / 1e9
    # Each trigger waits for its slot, and a late one moves the next slot no earlier than
    # itself: 9 frames span 7 periods at least, however late the host makes the first.
    assert gaps_s.sum() >= 0.95 * 7 * 0.05
    # Lateness is not carried on (the slots are absolute), so most intervals stay one period.
    assert 0.5 * 0.05 < np.median(gaps_s) < 1.5 * 0.05
    # Pacing invents no drops: every counted one is a whole missed slot in the stamps (a loaded host may stall).
    assert sensor.stats().device_drops == sum(missed_slots(frames, 20))


def test_slow_triggers_count_as_drops(fake):
    fake.SLOW_TRIGGERS, fake.SLOW_DELAY_S = {3, 6}, 0.1  # each stalls 4 periods of 25 ms
    sensor = radar(fps=40)
    with sensor:
        sensor.start()
        frames = stream_until_stopped(sensor, 8)
    missed = missed_slots(frames, 40)
    # Frames 2 and 5 (triggers 3 and 6) came at least 100 ms after the frame before: 3 slots missed each.
    assert missed[1] >= 3 and missed[4] >= 3
    # Every counted drop is a missed slot in the stamps, and each missed slot is counted.
    assert sensor.stats().device_drops == sum(missed)


def test_stop_from_another_thread_ends_frames(fake):
    sensor = radar(fps=50)
    sensor.open()
    sensor.start()
    late = frames_after_stop_from_another_thread(sensor, 3)
    sensor.close()
    assert late <= QUEUE_SIZE  # stop() waits for the device thread: only frames already queued follow
    assert names(fake)[-3:] == ["Stop", "Disconnect", "Clean"]


@pytest.mark.slow
@pytest.mark.timing
def test_no_frames_within_timeout(fake):
    fake.TRIGGER_DELAY_S = 1.0  # 5x timeout_s: a frame does not beat the timeout on a stalled host
    sensor = radar(timeout_s=0.2)
    sensor.open()
    sensor.start()
    with pytest.raises(DeviceTimeoutError, match="timeout_s"):
        next(sensor.frames())
    sensor.close()
    assert names(fake)[-3:] == ["Stop", "Disconnect", "Clean"]


def test_info_reports_sdk_identity(fake):
    sensor = radar()
    before = sensor.info()
    assert before.serial == "unknown" and before.shape == (5, 9)
    with sensor:
        info = sensor.info()
    assert info.model == "Walabot" and info.firmware == fake.VERSION and info.serial == "FAKE-0001"
    assert (info.dtype, info.fps, info.stamp_point) == ("uint8", 100.0, "after_trigger")


def test_identity_calls_are_optional(fake, monkeypatch):
    def missing_symbol():
        raise AttributeError("/usr/lib/libWalabotAPI.so: undefined symbol: Walabot_GetInstrumentsList")

    monkeypatch.setattr(fake, "GetInstrumentsList", missing_symbol)
    monkeypatch.delattr(fake, "GetVersion")
    sensor = radar()
    with sensor:
        info = sensor.info()
    assert (info.serial, info.firmware) == ("unknown", "unknown")


def test_life_cycle_misuse(fake):
    sensor = radar()
    sensor.close()
    with pytest.raises(DeviceError, match="open"):
        sensor.start()
    sensor.open()
    with pytest.raises(DeviceError, match="start"):
        next(sensor.frames())
    sensor.close()
    sensor.close()


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"profile": "short_range_imaging"}, r"axes \['phi', 'r', 'theta'\] do not apply"),
        ({"arena": {**SMALL_ARENA, "r": [50.0, 10.0, 5.0]}}, r"arena\.r: .*min < max"),
        ({"arena": {"r": [10.0, 50.0, 5.0], "phi": [-20.0, 20.0, 10.0]}}, "theta"),
    ],
)
def test_bad_options_are_config_errors(options, match):
    with pytest.raises(ConfigError, match=match):
        radar(**options)


def test_fake_state_machine_refuses_out_of_order_calls(fake):
    fake.Init()
    with pytest.raises(fake.WalabotError) as caught:
        fake.Start()
    assert caught.value.code == fake.WALABOT_ERR_GENERAL
    fake.ConnectAny()
    fake.SetProfile(fake.PROF_SENSOR)
    with pytest.raises(fake.WalabotError):
        fake.Trigger()
    fake.UNPLUGGED = True
    with pytest.raises(fake.WalabotError) as caught:
        fake.ConnectAny()
    assert caught.value.code == fake.WALABOT_INSTRUMENT_NOT_FOUND == 19
