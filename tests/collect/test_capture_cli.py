"""`saeda capture` and `saeda session ...` through typer's CliRunner (the demo has tests/model/test_demo.py).

Drivers are swapped for the fake sensor where a test needs frames without the
simulator; everything else (label checks, rig loading, disk checks, the
recorder, the writer, Zarr on disk) is the real code.
"""

import json

import numpy as np
import pytest
from capture_fakes import FakeSensor
from typer.testing import CliRunner

from saeda_collect import outputs
from saeda_collect.capture import run
from saeda_collect.cli.main import app
from saeda_collect.session.reader import Session

runner = CliRunner()
SHAPES = {"radar": ((5, 7), "uint8"), "lidar": ((60, 160), "uint16")}


@pytest.fixture
def fake_drivers(monkeypatch):
    built = []

    def make(config):
        shape, dtype = SHAPES[config.name]
        sensor = FakeSensor(config.name, config.fps, shape, dtype)
        sensor.config = config
        built.append(sensor)
        return sensor

    monkeypatch.setattr(run, "make_sensor", make)
    return built


def _capture(out, *extra, duration="1.2"):
    return runner.invoke(
        app, ["capture", "--simulate", "--task", "floor", "--label", "wet_tiles", "--duration", duration, "--out", str(out), *extra]
    )


@pytest.mark.slow
def test_capture_writes_one_session_that_list_info_verify_show(tmp_path, fake_drivers):
    result = _capture(tmp_path, "--operator", "ana", "--note", "hall B")
    assert result.exit_code == 0, result.output
    (folder,) = list(tmp_path.iterdir())
    assert str(folder) in result.output
    session = Session(folder)
    assert (session.status, session.task, session.label, session.record.operator, session.record.note) == (
        "complete",
        "floor",
        "wet_tiles",
        "ana",
        "hall B",
    )
    assert {s.config.get("surface") for s in fake_drivers} == {"wet_tiles"}
    assert {s.config.get("task") for s in fake_drivers} == {"floor"}
    assert session.record.rig["sensors"]["lidar"]["surface"] == "wet_tiles"

    listing = runner.invoke(app, ["session", "list", str(tmp_path)])
    assert listing.exit_code == 0 and session.session_id in listing.output and "complete" in listing.output
    info = json.loads(runner.invoke(app, ["session", "info", str(folder), "--json"]).output)
    assert info["sensors"]["lidar"]["frames"] == session.n_frames("lidar") >= 17
    t = session.seconds("lidar")
    assert info["sensors"]["lidar"]["fps_measured"] == pytest.approx((len(t) - 1) / (t[-1] - t[0]), abs=1e-3)  # from the stamps
    assert info["sensors"]["lidar"]["fps_measured"] < 2 * 17  # paced at 17 fps (unthrottled, the fake gives thousands)
    assert info["events"][-1]["detail"] == "duration"
    text = runner.invoke(app, ["session", "info", str(folder)])
    assert text.exit_code == 0 and "wet_tiles" in text.output
    assert runner.invoke(app, ["session", "verify", str(folder)]).exit_code == 0


@pytest.mark.slow
def test_quiet_capture_prints_only_the_session_path(tmp_path, fake_drivers):
    result = _capture(tmp_path, "--quiet", duration="0.5")
    assert result.exit_code == 0
    (folder,) = list(tmp_path.iterdir())
    assert result.output.strip() == str(folder)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--simulate", "--task", "floor", "--label", "wet"], "label 'wet' is not in task 'floor'"),
        (["--simulate", "--task", "cooking", "--label", "tiles"], "unknown task 'cooking'"),
        (["--task", "floor", "--label", "tiles"], "exactly one of --rig"),
        (["--simulate", "--task", "floor", "--label", "tiles", "--duration", "0"], "--duration 0.0: must be > 0"),
    ],
)
def test_bad_options_fail_in_one_line_without_a_session(tmp_path, fake_drivers, args, message):
    if "--duration" not in args:
        args = [*args, "--duration", "1"]
    result = runner.invoke(app, ["capture", *args, "--out", str(tmp_path / "out")])
    assert result.exit_code == 2
    assert message in result.output and len(result.output.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists() and fake_drivers == []


def _simulated_capture(out, *extra):
    """A real simulated capture (no fakes) of half a second."""
    result = runner.invoke(
        app, ["capture", "--simulate", "--task", "floor", "--label", "tiles", "--duration", "0.5", "--out", str(out), "--quiet", *extra]
    )
    assert result.exit_code == 0, result.output
    return Session(result.output.strip())


def _first_frames(session):
    return {s: session.frames(s)[:3] for s in session.sensors}


@pytest.mark.slow
def test_each_simulated_capture_draws_its_own_seed_and_records_it(tmp_path):
    a, b = (_simulated_capture(tmp_path / name) for name in "ab")
    seeds = [json.loads(runner.invoke(app, ["session", "info", str(s.path), "--json"]).output)["simulation"]["seed"] for s in (a, b)]
    assert all(isinstance(seed, int) for seed in seeds) and seeds[0] != seeds[1]
    assert {s["scene_seed"] for s in a.record.rig["sensors"].values()} == {seeds[0]}
    assert all(not np.array_equal(_first_frames(a)[s], _first_frames(b)[s]) for s in a.sensors)

    c, d = (_simulated_capture(tmp_path / name, "--seed", "7") for name in "cd")
    assert c.record.rig == d.record.rig and c.record.rig["sensors"]["lidar"]["scene_seed"] == 7
    assert all(np.array_equal(_first_frames(c)[s], _first_frames(d)[s]) for s in c.sensors)
    assert "simulated surface tiles  seed 7" in runner.invoke(app, ["session", "info", str(c.path)]).output


def test_bad_rig_toml_names_the_file_and_field(tmp_path):
    rig = tmp_path / "rig.toml"
    rig.write_text('name = "r"\n[sensors.lidar]\ndriver = "hps3d"\nport = "/dev/ttyACM0"\nfps = "fast"\n')
    result = runner.invoke(
        app, ["capture", "--rig", str(rig), "--task", "floor", "--label", "tiles", "--duration", "1", "--out", str(tmp_path / "o")]
    )
    assert result.exit_code == 2
    assert str(rig) in result.output and "sensors/lidar/fps" in result.output
    missing = runner.invoke(
        app,
        ["capture", "--rig", str(tmp_path / "nope.toml"), "--task", "floor", "--label", "tiles", "--duration", "1", "--out", str(tmp_path)],
    )
    assert missing.exit_code == 2 and "nope.toml: rig file not found" in missing.output


def test_unwritable_out_and_too_little_space_fail_before_capture(tmp_path, fake_drivers, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    result = _capture(blocker / "sessions")
    assert result.exit_code == 2 and "not writable" in result.output

    monkeypatch.setattr(outputs.shutil, "disk_usage", lambda p: type("U", (), {"free": 50 * 2**20})())
    result = _capture(tmp_path / "small", duration="300")
    assert result.exit_code == 2 and "--duration 300 s of capture needs up to" in result.output
    assert list((tmp_path / "small").iterdir()) == []


def test_session_commands_on_missing_paths_fail_in_one_line(tmp_path):
    for args in (["list", str(tmp_path / "none")], ["info", str(tmp_path)], ["repair", str(tmp_path)]):
        result = runner.invoke(app, ["session", *args])
        assert result.exit_code == 2 and result.output.startswith("error: "), args
    result = runner.invoke(app, ["session", "verify", str(tmp_path)])
    assert result.exit_code == 2 and "not a session folder" in result.output


def test_live_table_shows_rates_drops_and_link_state():
    from rich.console import Console

    from saeda_collect.capture.display import live_table
    from saeda_collect.capture.recorder import LiveStatus, SensorStatus

    status = LiveStatus(
        12.5,
        300.0,
        42_000_000,
        {
            "radar": SensorStatus(100, 8.0, 0, 0, 0, True),
            "lidar": SensorStatus(210, 16.5, 3, 7, 2, False),
        },
    )
    console = Console(record=True, width=140)
    console.print(live_table(status))
    text = console.export_text()
    assert "12.5 s / 300 s" in text and "42.0 MB written" in text
    lidar = next(line for line in text.splitlines() if "lidar" in line)
    assert [cell.strip() for cell in lidar.split("│")[2:7]] == ["16.5", "210", "3", "7", "2"]
    assert "reconnecting" in lidar
