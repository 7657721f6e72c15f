"""What a newcomer tripped on, on the lab side (issue 20, part 4): each a test that failed before its fix."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import zarr
from cli_checks import refused
from model_datasets import make_session

from saeda_collect.dataset import add_sessions, init_dataset
from saeda_collect.session.repair import chunk_file


@pytest.fixture(scope="module")
def pristine(tmp_path_factory) -> Path:
    return make_session(tmp_path_factory.mktemp("sessions"), "tiles", 6.0, seed=1)


def damaged_copy(session: Path, to: Path, chunk: int = 1) -> Path:
    """A copy of `session` with one byte flipped in lidar/frames chunk `chunk`."""
    copy = Path(shutil.copytree(session, to))
    path = chunk_file(zarr.open_array(copy / "lidar" / "frames", mode="r"), copy / "lidar" / "frames", chunk)
    data = bytearray(path.read_bytes())
    data[20] ^= 0x01
    path.write_bytes(bytes(data))
    return copy


def test_a_damaged_copy_of_a_session_already_in_the_dataset_is_the_one_line_refusal(pristine, tmp_path):
    ds = tmp_path / "ds"
    init_dataset(ds, "floor")
    add_sessions(ds, [pristine])
    copy = damaged_copy(pristine, tmp_path / "copy")
    refused(["dataset", "add", ds, copy], [str(copy), "lidar/frames is damaged", "nothing was added"])


# Every chunk read but the damaged one's waits, so the damaged chunk fails while its
# siblings are still in flight on zarr's event loop: the race a real `add` loses now and
# then (2 of 5 runs of `saeda dataset add` printed "Task was destroyed"), made certain.
SLOW_SIBLINGS = """
import asyncio, sys
from zarr.storage import LocalStore
ds, session, damaged = sys.argv[1:4]
get = LocalStore.get
async def slow_get(self, key, *args, **kwargs):
    if "frames/c/" in key and not key.endswith(damaged):
        await asyncio.sleep(0.5)
    return await get(self, key, *args, **kwargs)
LocalStore.get = slow_get
sys.argv = ["saeda", "dataset", "add", ds, session]
from saeda_collect.cli.main import main
main()
"""


@pytest.mark.slow
def test_a_refused_damaged_session_leaves_no_task_pending_at_exit(pristine, tmp_path):
    ds = tmp_path / "ds"
    init_dataset(ds, "floor")
    copy = damaged_copy(pristine, tmp_path / "copy")
    proc = subprocess.run(
        [sys.executable, "-c", SLOW_SIBLINGS, str(ds), str(copy), "lidar/frames/c/1/0/0"], capture_output=True, text=True, timeout=120
    )
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "lidar/frames is damaged" in lines[0], proc.stderr[-3000:]


def test_init_makes_the_folders_above_a_new_dataset(tmp_path):
    """The README's `saeda dataset init datasets/floor` where `datasets/` does not exist yet,
    as `capture --out` makes its folder."""
    from typer.testing import CliRunner

    from saeda_collect.cli.main import app
    from saeda_collect.dataset import list_versions

    target = tmp_path / "lab" / "datasets" / "floor"
    result = CliRunner().invoke(app, ["dataset", "init", str(target), "--task", "floor"])
    assert result.exit_code == 0, result.output
    assert list_versions(target) == []


WALABOT = 'name = "r"\n[sensors.radar]\ndriver = "walabot"\nprofile = "sensor"\nfps = 8\narena = { r = [10.0, 200.0, 2.0], theta = [-15.0, 15.0, 5.0], phi = [-45.0, 45.0, 1.5] }\n'


@pytest.mark.parametrize(
    ("extra", "field"),
    [('colour = "red"', "sensors/radar/colour"), ("timeout = 5", "sensors/radar/timeout"), ('port = "/dev/ttyACM0"', "sensors/radar/port")],
    ids=["unknown", "misspelt-timeout_s", "another-drivers-option"],
)
def test_a_key_the_sensors_driver_does_not_read_is_refused_naming_the_file_and_field(tmp_path, extra, field):
    from saeda_collect.config import load_rig
    from saeda_collect.errors import ConfigError

    rig = tmp_path / "rig.toml"
    rig.write_text(WALABOT + extra + "\n")
    with pytest.raises(ConfigError) as refusal:
        load_rig(rig)
    assert (
        str(refusal.value)
        == f"{rig}: field {field}: not an option of driver walabot; use one of arena, driver, filter, fps, image, modality, profile, reconnect_s, shape, threshold, timeout_s"
    )


def test_every_schema_error_of_a_rig_is_a_line_of_its_own(tmp_path):
    from typer.testing import CliRunner

    from saeda_collect.cli.main import app

    rig = tmp_path / "rig.toml"
    rig.write_text(WALABOT.replace("fps = 8", 'fps = "fast"') + 'colour = "red"\n[sensors.lidar]\ndriver = "hps3d"\nfps = 17\n')
    result = CliRunner().invoke(
        app, ["capture", "--rig", str(rig), "--task", "floor", "--label", "tiles", "--duration", "1", "--out", str(tmp_path / "o")]
    )
    lines = result.output.strip().splitlines()
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert [line.split(": field ")[1].split(":")[0] for line in lines] == ["sensors/lidar", "sensors/radar/colour", "sensors/radar/fps"], (
        lines
    )
    assert all(line.startswith(f"error: {rig}: field ") for line in lines)
    assert "'port' is a required property" in lines[0]


class _ReadKeys(dict):
    """Sensor options that remember every key a driver asks for."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.asked: set[str] = set()

    def get(self, key, default=None):
        self.asked.add(key)
        return super().get(key, default)

    def __contains__(self, key) -> bool:
        self.asked.add(key)
        return super().__contains__(key)


@pytest.mark.parametrize(
    ("driver", "options"),
    [
        ("hps3d", {"port": "loop://"}),
        ("walabot", {"profile": "sensor", "arena": {"r": [10, 200, 2], "theta": [-15, 15, 5], "phi": [-45, 45, 1.5]}}),
        ("simulated", {"modality": "radar"}),
        ("simulated", {"modality": "lidar"}),
    ],
)
def test_every_option_a_driver_reads_is_one_the_schema_allows_it(driver, options):
    """The schema's per-driver option lists are the one source of truth: a driver reading a
    key its list lacks would have that key refused in every rig file."""
    from saeda_collect.config import SensorConfig
    from saeda_collect.devices.registry import make_sensor
    from saeda_collect.validation import load_schema

    config = SensorConfig("s", driver, 8.0, _ReadKeys(options))
    sensor = make_sensor(config)
    if driver == "simulated":
        sensor.open()  # the simulator reads its arena when it opens
        sensor.close()
    sensor_schema = load_schema("rig")["$defs"]["sensor"]
    (allowed,) = [
        rule["then"]["propertyNames"]["enum"] for rule in sensor_schema["allOf"] if rule["if"]["properties"]["driver"]["const"] == driver
    ]
    assert config.options.asked - {"modality"} and config.options.asked <= set(allowed), config.options.asked - set(allowed)
    assert "reconnect_s" in allowed  # the capture reader asks every driver's sensor for it


def test_repair_names_the_damage_it_cannot_mend_and_fails(pristine, tmp_path):
    from typer.testing import CliRunner

    from saeda_collect.cli.main import app

    runner = CliRunner()
    sound = runner.invoke(app, ["session", "repair", str(pristine)])
    assert sound.exit_code == 0 and "nothing to repair" in sound.output
    copy = damaged_copy(pristine, tmp_path / "copy")
    result = runner.invoke(app, ["session", "repair", str(copy)])
    assert result.exit_code == 2 and "nothing to repair" not in result.output and "Traceback" not in result.output
    (line,) = result.output.strip().splitlines()
    assert line.startswith(
        f"error: {copy}: repair cannot mend: lidar/frames: chunk 1 (frames 17-33) is damaged: ValueError: Stored and computed checksum"
    ), line


def test_list_and_info_count_the_frames_a_killed_capture_holds_as_repair_keeps_them(tmp_path):
    """The writer grows the arrays ahead of their chunks (lidar 136 claimed for 51 on
    disk, radar 64 for 24): list showed the claim."""
    import json

    from capture_fakes import killed_session
    from typer.testing import CliRunner

    from saeda_collect.cli.main import app
    from saeda_collect.session.repair import repair

    path = killed_session(tmp_path / "sessions")
    runner = CliRunner()
    listed = runner.invoke(app, ["session", "list", str(tmp_path / "sessions")])
    assert listed.exit_code == 0 and "lidar 51, radar 24" in listed.output, listed.output
    info = json.loads(runner.invoke(app, ["session", "info", str(path), "--json"]).output)
    assert {s: v["frames"] for s, v in info["sensors"].items()} == {"lidar": 51, "radar": 24}
    assert info["sensors"]["lidar"]["fps_measured"] == pytest.approx(17.0, rel=1e-3)  # the stamps on disk, not fill values
    assert {(f.sensor, f.kept) for f in repair(path).sensors} == {("lidar", 51), ("radar", 24)}


@pytest.mark.slow
def test_session_info_shows_the_note_given_at_capture(tmp_path):
    from typer.testing import CliRunner

    from saeda_collect.cli.main import app

    runner = CliRunner()
    captured = runner.invoke(
        app,
        [
            "capture",
            "--simulate",
            "--task",
            "floor",
            "--label",
            "tiles",
            "--duration",
            "1",
            "--out",
            str(tmp_path),
            "--quiet",
            "--note",
            "puddle near the door",
        ],
    )
    assert captured.exit_code == 0, captured.output
    (session,) = [p for p in tmp_path.iterdir() if p.is_dir()]
    info = runner.invoke(app, ["session", "info", str(session)])
    assert info.exit_code == 0 and "note puddle near the door" in info.output, info.output


def test_label_history_counts_one_change_in_the_singular(pristine, tmp_path):
    from typer.testing import CliRunner

    from saeda_collect.cli.main import app

    runner, session = CliRunner(), shutil.copytree(pristine, tmp_path / "s")
    assert runner.invoke(app, ["label", "set", str(session), "--window", "0", "--label", "wet_tiles", "--annotator", "ana"]).exit_code == 0
    assert "  history (1 change):" in runner.invoke(app, ["label", "show", str(session), "--history"]).output
    assert runner.invoke(app, ["label", "set", str(session), "--window", "0", "--label", "leather", "--annotator", "ana"]).exit_code == 0
    assert "  history (2 changes):" in runner.invoke(app, ["label", "show", str(session), "--history"]).output


def test_coverage_is_capped_at_one_when_stamp_jitter_lands_an_extra_frame_in_a_window():
    """17 fps for 5 s expects 85 frames; a frame stamped 1 ms early lands an 86th inside
    the window (two 30 s simulated captures: 2 of 18 lidar and 5 of 18 radar windows).
    It is not more data than expected: the coverage is 1.0, the span keeps all 86 frames."""
    import numpy as np

    from saeda_collect.windows import frame_span

    t = np.arange(0, 200) / 17.0
    t[85] -= 0.001  # due at 5.000 s, stamped at 4.999 s
    span = frame_span(t, 0.0, 5.0, 5.0 * 17)
    assert (span.start, span.stop, span.coverage) == (0, 86, 1.0)
    assert frame_span(t, 0.0, 5.0, 5.0 * 17 + 10).coverage == round(86 / 95, 4)  # below 1: frames missing, as before
