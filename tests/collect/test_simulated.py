"""The simulated rig: shapes, determinism, pacing, faults, physics and separability."""

import time
from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest

from saeda_collect.config import SensorConfig, simulated_rig
from saeda_collect.devices.registry import make_sensor
from saeda_collect.errors import ConfigError, DeviceNotFoundError, LabelError
from saeda_collect.simulation import features as F
from saeda_collect.simulation import make_renderer, render_frames
from saeda_collect.simulation.sensor import SimulatedSensor
from saeda_collect.simulation.surfaces import LIDAR_LOW_AMPLITUDE, LIDAR_SATURATED

RIG = simulated_rig(seed=3)
WET_PAIRS = [("wooden_floor", "wet_wooden_floor"), ("tiles", "wet_tiles"), ("leather", "wet_leather")]


def sensor(name: str, **options) -> SimulatedSensor:
    base = RIG.sensors[name]
    return make_sensor(SensorConfig(base.name, base.driver, base.fps, {**base.options, **options}))


def take(s: SimulatedSensor, n: int) -> list:
    out = []
    for frame in s.frames():
        out.append(frame)
        if len(out) == n:
            break
    return out


def stream(s: SimulatedSensor, n: int) -> list:
    s.open()
    s.start()
    frames = take(s, n)
    s.close()
    return frames


@pytest.mark.parametrize("name, dtype", [("lidar", np.uint16), ("radar", np.uint8)])
def test_frames_have_the_configured_shape_dtype_and_info(name, dtype):
    s = sensor(name, surface="tiles", realtime=False)
    assert isinstance(s, SimulatedSensor)
    frames = stream(s, 5)
    assert all(f.data.shape == RIG.sensors[name].frame_shape() and f.data.dtype == dtype for f in frames)
    assert [f.counter for f in frames] == list(range(5))
    assert all(a.stamp_ns <= b.stamp_ns for a, b in pairwise(frames))
    info = s.info()
    assert (info.model, info.firmware, info.stamp_point) == (f"simulated-{name}", "sim-1", "arrival")
    assert info.shape == RIG.sensors[name].frame_shape() and info.dtype == np.dtype(dtype).name


def test_lidar_sees_the_floor_at_360_mm_and_sandpaper_at_250_mm():
    floor = render_frames("lidar", "tiles", "floor", np.arange(10) / 17, (60, 160), 0, 0)
    sheet = render_frames("lidar", "500", "sandpaper", np.arange(10) / 17, (60, 160), 0, 0)
    centre = np.s_[:, 25:35, 70:90]
    assert abs(np.median(floor[centre]) - 360) < 20 and abs(np.median(sheet[centre]) - 250) < 20


@pytest.mark.parametrize("name", ["lidar", "radar"])
def test_same_seeds_give_identical_frames_and_render_frames_agrees(name):
    a = [f.data for f in stream(sensor(name, surface="wet_tiles", realtime=False), 20)]
    b = [f.data for f in stream(sensor(name, surface="wet_tiles", realtime=False), 20)]
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    cfg = RIG.sensors[name]
    t = np.arange(20) / cfg.fps
    pure = render_frames(name, "wet_tiles", "floor", t, cfg.frame_shape(), cfg.get("seed"), cfg.get("scene_seed"))
    assert np.array_equal(np.stack(a), pure)
    other = [f.data for f in stream(sensor(name, surface="wet_tiles", realtime=False, seed=99, scene_seed=99), 20)]
    assert not np.array_equal(np.stack(a), np.stack(other))


STALL_S = 0.5  # the consumer stops taking frames this long: about 8 frame periods at 17 fps


@pytest.mark.slow
@pytest.mark.timing
def test_realtime_pacing_holds_the_frame_rate_without_drift():
    """Frame i is due i / fps after start(): never handed out before it, and a consumer
    that stalls does not push the later frames back (the deadlines are absolute)."""
    s = sensor("lidar", surface="leather")
    s.open()
    before_ns = time.monotonic_ns()
    s.start()
    frames = []
    for frame in s.frames():
        frames.append(frame)
        if len(frames) == 2:
            time.sleep(STALL_S)
        if len(frames) == 18:  # 17 periods: ~1 s
            break
    s.close()
    late_s = [(f.stamp_ns - before_ns) / 1e9 - i / 17 for i, f in enumerate(frames)]
    assert min(late_s) > -0.001  # none early: it is paced
    # Sleeping a period per frame (drift) would leave the last frames STALL_S late or more,
    # and pacing 25% slow about as late; a host only delays each one by its wake-up.
    assert min(late_s[-3:]) < STALL_S / 2, late_s


def open_once_plugged(s: SimulatedSensor, hang_s: float = 30.0) -> list[DeviceNotFoundError]:
    """Retry open() until it works; returns the refusals (the deadline only bounds a hang)."""
    refusals = []
    deadline = time.monotonic() + hang_s
    while True:
        try:
            s.open()
            return refusals
        except DeviceNotFoundError as err:
            assert time.monotonic() < deadline, f"still unplugged after {hang_s:g} s"
            refusals.append(err)
            time.sleep(0.02)


def test_unplug_raises_then_open_fails_until_the_outage_is_over_and_counter_jumps():
    s = sensor("lidar", surface="tiles", realtime=False, unplug_at_s=0.5, unplug_for_s=0.4)
    s.open()
    s.start()
    got = []
    before = time.monotonic()
    with pytest.raises(DeviceNotFoundError):
        for frame in s.frames():
            got.append(frame.counter)
    assert got == list(range(9))  # frames up to t = 0.5 s at 17 fps
    refusals = open_once_plugged(s)
    assert time.monotonic() - before >= 0.4  # the outage began after `before` and lasted 0.4 s
    assert all("unplugged" in str(err) for err in refusals)
    s.start()
    resumed = take(s, 3)
    assert resumed[0].counter >= 9 + 7  # ceil(0.4 s * 17 fps) frames lost
    assert [f.counter for f in resumed] == list(range(resumed[0].counter, resumed[0].counter + 3))
    s.close()
    s.close()  # safe twice


def test_drop_every_skips_counter_values_and_counts_them():
    s = sensor("radar", surface="tiles", realtime=False, drop_every=4)
    frames = stream(s, 9)
    assert [f.counter for f in frames] == [0, 1, 2, 4, 5, 6, 8, 9, 10]
    assert s.stats().device_drops == 2


def test_wet_surfaces_lose_lidar_returns_in_device_codes_dry_ones_rarely():
    t = np.arange(60) / 17
    for dry, wet in WET_PAIRS:
        d = render_frames("lidar", dry, "floor", t, (60, 160), 1, 1)
        w = render_frames("lidar", wet, "floor", t, (60, 160), 1, 1)
        assert (d >= LIDAR_LOW_AMPLITUDE).mean() < 0.01, dry
        assert (w >= LIDAR_LOW_AMPLITUDE).mean() > 0.05, wet
        assert set(np.unique(w[w >= 65000])) <= {LIDAR_LOW_AMPLITUDE, LIDAR_SATURATED}


def test_radar_return_drops_on_wet_surfaces():
    t = np.arange(40) / 8
    for dry, wet in WET_PAIRS:
        floor = np.s_[:, :, 8:30]  # range bins around the floor arc (36-70 cm)
        d = render_frames("radar", dry, "floor", t, (61, 96), 2, 2)[floor].mean()
        w = render_frames("radar", wet, "floor", t, (61, 96), 2, 2)[floor].mean()
        assert w < 0.85 * d, (dry, d, w)


def test_paired_sensors_share_the_scene_wetness_over_time():
    """Where the lidar loses more returns (more water), the radar return is weaker."""
    lidar = make_renderer("lidar", "wet_tiles", "floor", (60, 160), 1, scene_seed=7)
    radar = make_renderer("radar", "wet_tiles", "floor", (61, 96), 2, scene_seed=7)
    t = np.arange(0, 60, 0.5)
    lost = [(lidar.frame(x) >= LIDAR_LOW_AMPLITUDE).mean() for x in t]
    power = [np.mean([radar.frame(x + d)[:, 8:30].mean() for d in (0, 0.125, 0.25)]) for x in t]
    assert np.corrcoef(lost, power)[0, 1] < -0.3


def test_bad_options_fail_with_one_line_naming_the_value():
    with pytest.raises(LabelError, match="marble"):
        sensor("lidar", surface="marble")
    with pytest.raises(ConfigError, match="sonar"):
        make_sensor(SensorConfig("sonar", "simulated", 10.0, {}))


@pytest.mark.train
@pytest.mark.slow
def test_lidar_beats_radar_on_floors_and_radar_beats_lidar_on_sandpaper():
    plan = F.SessionPlan(sessions_per_class=4, duration_s=24.0, seed=11)
    score = {}
    for task in ("floor", "sandpaper"):
        for modality in ("lidar", "radar"):
            x, y, groups = F.dataset(modality, task, plan)
            score[task, modality] = F.session_split_score(task, x, y, groups, folds=4)
    assert score["floor", "lidar"] > score["floor", "radar"] + 0.05, score
    assert score["sandpaper", "radar"] > score["sandpaper", "lidar"], score


# Rig values the simulator was given unchecked (issue 20 part 5): one line each, before a
# frame is allocated, from the check the walabot driver makes (config.check_arena).

BAD_RIG_VALUES = {
    "zero resolution": (
        {"arena": {"r": [10.0, 200.0, 0.0], "theta": [-15.0, 15.0, 5.0], "phi": [-45.0, 45.0, 1.5]}},
        ["sensors.radar.arena.r", "resolution > 0"],
    ),
    "max below min": (
        {"arena": {"r": [200.0, 10.0, 2.0], "theta": [-15.0, 15.0, 5.0], "phi": [-45.0, 45.0, 1.5]}},
        ["sensors.radar.arena.r", "min < max"],
    ),
    "huge shape": ({"shape": [60000, 60000]}, ["sensors.radar", "[60000, 60000]", "3600000000 values"]),
    "huge arena": (
        {"arena": {"r": [10.0, 200.0, 1e-4], "theta": [-15.0, 15.0, 5.0], "phi": [-45.0, 45.0, 1e-3]}},
        ["sensors.radar", "values"],
    ),
}


def toml_value(value) -> str:
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(v)}" for k, v in value.items()) + " }"
    return "[" + ", ".join(map(str, value)) + "]"


def rig_file(folder: Path, radar: dict) -> Path:
    """A rig TOML of simulated sensors whose radar has `radar` options."""
    options = "".join(f"{k} = {toml_value(v)}\n" for k, v in radar.items())
    path = folder / "rig.toml"
    path.write_text(
        f'name = "probe"\n[sensors.radar]\ndriver = "simulated"\nfps = 8\n{options}[sensors.lidar]\ndriver = "simulated"\nfps = 17\n'
    )
    return path


@pytest.mark.parametrize("case", sorted(BAD_RIG_VALUES))
def test_the_simulated_driver_refuses_bad_rig_values_before_allocating(tmp_path, case):
    from bombs import traced_peak
    from cli_checks import refused

    options, names = BAD_RIG_VALUES[case]
    with pytest.raises(ConfigError):
        sensor("radar", **options)
    rig = rig_file(tmp_path, options)
    _, peak = traced_peak(
        lambda: refused(["capture", "--rig", rig, "--task", "floor", "--label", "tiles", "--duration", "1", "--out", tmp_path / "o"], names)
    )
    assert peak < 16 << 20, peak
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())  # no session started
