"""Route sessions: the simulated robot crosses surfaces in turn, and both sensors see each
boundary sweep through their view at the same moment; the route is kept as the
simulator's truth, never as a label."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from saeda_collect.capture.run import simulated_capture_rig
from saeda_collect.capture.simulated import record_simulated
from saeda_collect.cli.main import app
from saeda_collect.errors import ConfigError
from saeda_collect.labels import load_session_labels
from saeda_collect.session.reader import Session
from saeda_collect.session.verify import verify
from saeda_collect.simulation.render import make_renderer
from saeda_collect.simulation.route import Leg, change_times, make_route_renderer, parse_route, surface_at, window_truth

runner = CliRunner()
LEGS = (Leg("tiles", 10.0), Leg("thick_carpet", 8.0), Leg("wet_tiles", 6.0))


def test_a_route_reads_as_legs_and_changes():
    legs = parse_route(" tiles:10, thick_carpet:8 ,wet_tiles:6", "floor")
    assert legs == LEGS and change_times(legs) == [10.0, 18.0]
    assert [surface_at(legs, t) for t in (0.0, 9.9, 10.0, 17.9, 18.0, 99.0)] == [
        "tiles",
        "tiles",
        "thick_carpet",
        "thick_carpet",
        "wet_tiles",
        "wet_tiles",
    ]
    assert parse_route("120:5,1000:5", "sandpaper") == (Leg("120", 5.0), Leg("1000", 5.0))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("tiles:10,lava:3", "surface 'lava' is not in task 'floor'"),
        ("tiles=10", "'tiles=10' is not SURFACE:SECONDS"),
        ("tiles:ten", "'ten' in 'tiles:ten' is not a number of seconds"),
        ("tiles:0", "tiles:0.0 must last more than 0"),
        ("tiles:nan", "must last more than 0"),
        ("tiles:1e9", "at most 86400 seconds"),
        (",".join(["tiles:1"] * 101), "a route has 1 to 100 legs, not 101"),
    ],
)
def test_a_bad_route_is_one_line_naming_its_part(text, message):
    with pytest.raises(ConfigError, match=message):
        parse_route(text, "floor")


def test_both_sensors_see_the_boundary_sweep_through_their_view_at_the_change():
    lidar = make_route_renderer("lidar", LEGS, "floor", (60, 160), seed=1, scene_seed=7)
    radar = make_route_renderer("radar", LEGS, "floor", (61, 96), seed=0, scene_seed=7)
    tiles_l, carpet_l = (make_renderer("lidar", s, "floor", (60, 160), 1, 7) for s in ("tiles", "thick_carpet"))
    tiles_r, carpet_r = (make_renderer("radar", s, "floor", (61, 96), 0, 7) for s in ("tiles", "thick_carpet"))
    crossing = lidar.crossings[0]
    assert 1.0 < crossing < 4.0  # the view's width over the robot's speed
    before, after = 10.0 - crossing / 2 - 0.1, 10.0 + crossing / 2 + 0.1
    np.testing.assert_array_equal(lidar.frame(before), tiles_l.frame(before))
    np.testing.assert_array_equal(lidar.frame(after), carpet_l.frame(after))
    np.testing.assert_array_equal(radar.frame(before), tiles_r.frame(before))
    np.testing.assert_array_equal(radar.frame(after), carpet_r.frame(after))
    half = lidar.frame(10.0)  # the change time: half the view on each floor, the far half already carpet
    np.testing.assert_array_equal(half[:, :80], tiles_l.frame(10.0)[:, :80])
    np.testing.assert_array_equal(half[:, 80:], carpet_l.frame(10.0)[:, 80:])
    mixed = radar.frame(10.0).astype(float)
    expected = 0.5 * tiles_r.frame(10.0).astype(float) + 0.5 * carpet_r.frame(10.0).astype(float)
    assert np.abs(mixed - expected).max() <= 0.5  # the two floors' powers in the view's proportion, rounded


def test_windows_know_their_true_surface_and_whether_they_straddle_a_change():
    assert window_truth(LEGS, 3.0, 8.0) == ("tiles", False)
    assert window_truth(LEGS, 9.0, 14.0) == ("thick_carpet", True)  # the middle (11.5 s) is on carpet
    assert window_truth(LEGS, 6.0, 11.0) == ("tiles", True)
    assert window_truth(LEGS, 18.0, 23.0) == ("wet_tiles", False)  # starts at the change: nothing of carpet's time


@pytest.mark.slow
def test_a_fast_route_capture_stores_the_route_as_the_simulators_truth_and_no_label(tmp_path: Path):
    rig = simulated_capture_rig("floor", None, seed=5, route=LEGS)
    result = record_simulated(rig, tmp_path, task="floor", label=None, duration_s=24.0)
    assert verify(result.path) == []
    session = Session(result.path)
    assert session.label is None and load_session_labels(session).default is None
    assert session.n_frames("lidar") == 24 * 17 and session.n_frames("radar") == 24 * 8
    shown = json.loads(runner.invoke(app, ["session", "info", str(result.path), "--json"]).output)
    assert shown["label"] is None and shown["simulation"]["route"] == [["tiles", 10.0], ["thick_carpet", 8.0], ["wet_tiles", 6.0]]
    t = session.seconds("radar")
    assert np.allclose(np.diff(t), 1 / 8) and 0 < t[0] < 0.01  # nominal times, as the frames were rendered
    renderer = make_route_renderer("radar", LEGS, "floor", tuple(session.frames("radar").shape[1:]), seed=5, scene_seed=5)
    for i in (0, 79, 80, 81, 150):  # around the first change (10 s: frame 80) the frames are the route's
        np.testing.assert_array_equal(session.frames("radar")[i], renderer.frame(i / 8))


@pytest.mark.slow
def test_real_time_and_fast_captures_record_the_same_frames(tmp_path: Path):
    legs = "tiles:1,leather:1"
    args = ["capture", "--simulate", "--task", "floor", "--route", legs, "--seed", "2", "--quiet"]
    real = runner.invoke(app, [*args, "--out", str(tmp_path / "real")])
    fast = runner.invoke(app, [*args, "--fast", "--out", str(tmp_path / "fast")])
    assert real.exit_code == 0 and fast.exit_code == 0, real.output + fast.output
    a, b = (Session(r.output.strip().splitlines()[-1]) for r in (real, fast))
    for sensor in ("lidar", "radar"):
        common = np.intersect1d(np.asarray(a.counter(sensor)), np.asarray(b.counter(sensor)))
        assert len(common) >= 8
        for c in common[:: max(1, len(common) // 4)]:
            ia, ib = (int(np.flatnonzero(np.asarray(s.counter(sensor)) == c)[0]) for s in (a, b))
            np.testing.assert_array_equal(a.frames(sensor)[ia], b.frames(sensor)[ib])


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--simulate", "--route", "tiles:5", "--label", "tiles"], "--route renders its own surfaces and stores no label: drop --label"),
        (["--simulate", "--route", "tiles:5", "--duration", "3"], "--duration 3 but the route lasts 5 s: drop --duration"),
        (["--rig", "rig.toml", "--route", "tiles:5"], "--route and --fast drive the simulator: add --simulate"),
        (["--simulate", "--label", "tiles"], "--duration SECONDS is required (or give --route)"),
        (["--simulate", "--route", "tiles:5,wet:5"], "surface 'wet' is not in task 'floor'"),
    ],
)
def test_route_requests_that_cannot_be_met_are_one_line_errors(tmp_path: Path, args, message):
    result = runner.invoke(app, ["capture", "--task", "floor", "--out", str(tmp_path), *args])
    assert result.exit_code == 2 and result.output.count("\n") == 1 and message in result.output, result.output
    assert list(tmp_path.iterdir()) == []


def test_a_sandpaper_route_slides_the_next_sheet_under_the_static_rig():
    legs = parse_route("120:6,1000:6", "sandpaper")
    radar = make_route_renderer("radar", legs, "sandpaper", (61, 96), seed=0, scene_seed=3)
    assert radar.crossings == [2.0]  # SHEET_SWAP_S: the rig does not move
    coarse, fine = (make_renderer("radar", s, "sandpaper", (61, 96), 0, 3) for s in ("120", "1000"))
    np.testing.assert_array_equal(radar.frame(4.9), coarse.frame(4.9))
    np.testing.assert_array_equal(radar.frame(7.1), fine.frame(7.1))
    assert not np.array_equal(radar.frame(6.0), coarse.frame(6.0)) and not np.array_equal(radar.frame(6.0), fine.frame(6.0))
