"""`saeda session import`: ROS 2 bags (MCAP and sqlite3 storage) and plain MCAP (protobuf,
JSON) written by the libraries' own writers become sessions that verify, with the frames
that were written and the stamps of the chosen clock; damage and odd streams are refused
in one line or kept as warnings."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from cli_checks import refused, runner
from ros_recordings import (
    LIDAR_FPS,
    LOG_DELAY_NS,
    MAP_TOML,
    RADAR_FPS,
    T0,
    first_chunk_offset,
    lidar_mm,
    radar_power,
    stamps,
    storage_file,
    write_json_mcap,
    write_lying_cloud_bag,
    write_odd_bag,
    write_protobuf_mcap,
    write_ros1_bag,
    write_ros2_bag,
)

from saeda_collect.cli.main import app
from saeda_collect.devices.hps3d.protocol import INVALID_MIN
from saeda_collect.errors import ConfigError
from saeda_collect.interop.importer import import_recording
from saeda_collect.interop.importmap import load_map, map_from_dict
from saeda_collect.interop.messages import NO_DEPTH
from saeda_collect.session.reader import Session
from saeda_collect.session.verify import verify
from saeda_collect.windows import compute_windows

SECONDS = 6
LIDAR, RADAR = lidar_mm(SECONDS * LIDAR_FPS), radar_power(SECONDS * RADAR_FPS)


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    """A ROS 2 bag in each storage, holding the same frames."""
    root = tmp_path_factory.mktemp("bags")
    return {storage: write_ros2_bag(root / storage, storage, LIDAR, RADAR) for storage in ("mcap", "sqlite3")}


def write_map(tmp_path, clock="header", radar_shape="61, 96", extra=""):
    path = tmp_path / "map.toml"
    path.write_text(MAP_TOML.format(clock=clock, radar_shape=radar_shape) + extra)
    return path


def stored_lidar(mm):
    """What the session keeps of the lidar written: mm, every invalid pixel the code NO_DEPTH."""
    return np.where(mm >= INVALID_MIN, NO_DEPTH, mm).astype(np.uint16)


@pytest.mark.slow
@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
@pytest.mark.parametrize("as_file", [False, True], ids=["bag folder", "storage file"])
@pytest.mark.parametrize("clock", ["header", "log_time"])
def test_a_ros2_bag_becomes_a_session_that_verifies_with_the_frames_written(bags, tmp_path, storage, as_file, clock):
    recording = storage_file(bags[storage]) if as_file else bags[storage]
    report = import_recording(recording, load_map(write_map(tmp_path, clock)), tmp_path / "sessions")
    assert verify(report.session) == [] and report.warnings == [] and report.stopped is None
    session = Session(report.session)
    assert np.array_equal(session.frames("lidar")[:], stored_lidar(LIDAR))
    assert np.array_equal(session.frames("radar")[:], RADAR)
    delay = LOG_DELAY_NS if clock == "log_time" else 0
    assert np.array_equal(session.stamps_ns("lidar"), stamps(len(LIDAR), LIDAR_FPS) + delay)
    assert np.array_equal(session.stamps_ns("radar"), stamps(len(RADAR), RADAR_FPS) + delay)
    assert session.record.imported["clock"] == clock and session.record.imported["stopped"] is None
    lidar = session.info("lidar")
    assert (lidar.modality, lidar.units, lidar.dtype, lidar.invalid_min) == ("lidar", "mm", "uint16", INVALID_MIN)
    assert len(compute_windows(session)) == 1  # 6 s: one 5 s window over both sensors


@pytest.mark.slow
def test_an_imported_session_enters_a_dataset(bags, tmp_path):
    from saeda_collect.dataset import add_sessions, init_dataset, open_version

    report = import_recording(bags["mcap"], load_map(write_map(tmp_path)), tmp_path / "sessions")
    init_dataset(tmp_path / "ds", "floor")
    add_sessions(tmp_path / "ds", [report.session])
    version = open_version(str(tmp_path / "ds"))
    frames = version.window_frames(report.session.name, 0)
    assert np.array_equal(frames["lidar"], stored_lidar(LIDAR)[: len(frames["lidar"])])


@pytest.mark.slow
def test_a_protobuf_mcap_reads_rep118_depth_and_keeps_what_the_map_says(tmp_path):
    depth = lidar_mm(3 * LIDAR_FPS, shape=(24, 32))
    depth[:, 0, 0] = 0  # REP 118: 0 mm is no return
    radar = radar_power(3 * RADAR_FPS, shape=(5, 7))
    recording = write_protobuf_mcap(tmp_path / "rig.mcap", depth, radar)
    path = tmp_path / "map.toml"
    path.write_text(
        'task = "floor"\nunlabelled = true\nclock = "header"\n[sensors.lidar]\ntopic = "/depth"\nfps = 17\n'
        '[sensors.radar]\ntopic = "/radar"\nfps = 8\nunits = "power"\n'
    )
    report = import_recording(recording, load_map(path), tmp_path / "out")
    session = Session(report.session)
    assert verify(report.session) == [] and session.label is None
    expected = np.where((depth == 0) | (depth >= INVALID_MIN), NO_DEPTH, depth)
    assert np.array_equal(session.frames("lidar")[:], expected)
    assert np.array_equal(session.frames("radar")[:], radar)  # 32FC1 with units given: as it is, not metres
    assert session.info("radar").units == "power" and session.info("radar").invalid_min is None
    assert np.array_equal(session.stamps_ns("radar"), stamps(len(radar), RADAR_FPS))


def test_a_json_mcap_array_takes_the_maps_shape_and_dtype(tmp_path):
    radar = (radar_power(12, shape=(2, 3)) * 200).astype(np.uint8)
    recording = write_json_mcap(tmp_path / "rig.mcap", radar)
    path = tmp_path / "map.toml"
    path.write_text(
        'task = "floor"\nlabel = "tiles"\nclock = "log_time"\n[sensors.radar]\ntopic = "/radar"\nfield = "power"\n'
        'shape = [2, 3]\ndtype = "uint8"\nfps = 8\n'
    )
    report = import_recording(recording, load_map(path), tmp_path / "out")
    session = Session(report.session)
    assert verify(report.session) == [] and np.array_equal(session.frames("radar")[:], radar)
    assert np.array_equal(session.stamps_ns("radar"), stamps(12, RADAR_FPS) + LOG_DELAY_NS)


@pytest.mark.slow
def test_a_bag_cut_in_the_middle_is_refused_or_imported_up_to_the_cut(bags, tmp_path):
    data = storage_file(bags["mcap"]).read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    map_file, out = write_map(tmp_path), tmp_path / "sessions"
    refused(["session", "import", cut, "--map", map_file, "--out", out], ["cut.mcap", "damaged", "--partial"])
    assert not out.exists() or list(out.iterdir()) == []  # nothing left behind, not even the staging folder
    result = runner.invoke(app, ["session", "import", str(cut), "--map", str(map_file), "--out", str(out), "--partial"])
    assert result.exit_code == 0, result.output
    assert "recording cut: reading stopped at byte" in result.output
    (session_path,) = out.iterdir()
    assert verify(session_path) == []
    session = Session(session_path)
    n = session.n_frames("lidar")
    assert 0 < n < len(LIDAR) and np.array_equal(session.frames("lidar")[:], stored_lidar(LIDAR[:n]))
    assert session.record.imported["stopped"].startswith("at byte") and session.events[-1].kind == "recording_cut"


def test_a_cut_sqlite_bag_is_refused_in_one_line(bags, tmp_path):
    data = storage_file(bags["sqlite3"]).read_bytes()
    cut = tmp_path / "cut.db3"
    cut.write_bytes(data[: len(data) // 2])
    refused(
        ["session", "import", cut, "--map", write_map(tmp_path), "--out", tmp_path / "s", "--partial"], ["cut.db3", "nothing was imported"]
    )
    assert not (tmp_path / "s").exists()


def test_a_topic_the_recording_lacks_is_named(bags, tmp_path):
    map_file = write_map(tmp_path)
    map_file.write_text(map_file.read_text().replace("/radar/image", "/radar/missing"))
    refused(["session", "import", bags["sqlite3"], "--map", map_file, "--out", tmp_path / "s"], ["/radar/missing", "/lidar/points"])


def test_a_frame_of_the_wrong_size_is_refused_or_skipped(bags, tmp_path):
    map_file = write_map(tmp_path, radar_shape="61, 95")  # 5856 values a message, 5795 asked for
    refused(["session", "import", bags["sqlite3"], "--map", map_file, "--out", tmp_path / "s"], ["/radar/image", "message 0", "61, 95"])


@pytest.mark.parametrize(
    "text, names",
    [
        ('task = "floor"\nlabel = "tiles"\nclock = "wall"\n[sensors.lidar]\ntopic = "/l"\nfps = 17\n', ["clock"]),
        ('task = "floor"\nlabel = "grass"\nclock = "header"\n[sensors.lidar]\ntopic = "/l"\nfps = 17\n', ["grass", "floor"]),
        ('task = "floor"\nclock = "header"\n[sensors.lidar]\ntopic = "/l"\nfps = 17\n', ["label"]),
        (
            'task = "floor"\nlabel = "tiles"\nclock = "header"\n[sensors.lidar]\ntopic = "/l"\nfps = 17\n[sensors.radar]\ntopic = "/l"\nfps = 8\n',
            ["one topic"],
        ),
        ('task = "floor"\nlabel = "tiles"\nclock = "header"\n[sensors."../x"]\ntopic = "/l"\nfps = 17\n', ["sensors"]),
        ('task = "floor"\nlabel = "tiles"\nclock = "header"\n[sensors.lidar]\ntopic = "/l"\nfps = 17\nfile = "/etc/passwd"\n', ["file"]),
        ('task = "floor"\nlabel = "tiles"\n[labels]\n', ["clock"]),
    ],
)
def test_a_bad_map_is_one_line_naming_the_field(tmp_path, text, names):
    path = tmp_path / "map.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_map(path)
    assert "\n" not in str(err.value) and str(path) in str(err.value) and all(n in str(err.value) for n in names), str(err.value)


def test_the_map_round_trips_through_its_toml(tmp_path):
    original = load_map(
        write_map(tmp_path, extra='[labels]\ntopic = "/saeda/labels"\nkey = "label"\nlength_s = 5\nstride_s = 3\nmin_coverage = 0.9\n')
    )
    from saeda_collect.interop.importmap import to_toml

    (tmp_path / "again.toml").write_text(to_toml(original))
    again = load_map(tmp_path / "again.toml")
    assert again.to_dict() == original.to_dict() == map_from_dict(original.to_dict(), "x").to_dict()


MISSING_ROSBAGS = (
    "import sys; sys.modules['rosbags'] = None; from saeda_collect.cli.main import main; main()"  # a lab install without [ros]
)


@pytest.mark.slow
def test_without_the_ros_extra_import_names_it_in_one_line(tmp_path):
    ran = subprocess.run(
        [
            sys.executable,
            "-c",
            MISSING_ROSBAGS,
            "session",
            "import",
            str(tmp_path / "x.mcap"),
            "--map",
            str(tmp_path / "m.toml"),
            "--out",
            str(tmp_path / "s"),
        ],
        capture_output=True,
        text=True,
    )
    assert ran.returncode == 2 and ran.stderr.strip().splitlines() == [
        "error: saeda session import needs the ros extra (rosbags is not installed): pip install 'saeda[ros]'"
    ]


def test_backward_repeated_and_reshaped_frames_are_skipped_and_an_odd_rate_is_kept_as_warnings(tmp_path):
    period = int(1e9 / LIDAR_FPS)
    lidar = [T0 + k * period for k in range(40)]
    lidar[10] = lidar[8]  # repeats frame 8's stamp
    lidar[20] = lidar[19] - 1  # goes back
    widths = [4] * 40
    widths[30] = 5
    radar = [T0 + k * 250_000_000 for k in range(10)]  # 4 Hz where the map says 8
    bag = write_odd_bag(tmp_path / "odd", lidar, widths, radar)
    report = import_recording(bag, load_map(write_map(tmp_path, radar_shape="2, 3")), tmp_path / "out")
    assert verify(report.session) == []
    session = Session(report.session)
    assert np.array_equal(session.array("lidar", "counter")[:], [k for k in range(40) if k not in (10, 20, 30)])
    assert np.array_equal(session.frames("lidar")[:, 0, 0], [k + 1 for k in range(40) if k not in (10, 20, 30)])
    lidar_warnings, radar_warnings = session.stats("lidar").warnings, session.stats("radar").warnings
    assert len(lidar_warnings) == 2 and radar_warnings and report.warnings == [*lidar_warnings, *radar_warnings]
    assert "2 of 40 messages skipped, their stamp went back or repeated (first: message 10" in lidar_warnings[0]
    assert "1 of 40 messages skipped, their frame's shape" in lidar_warnings[1] and "[1, 5]" in lidar_warnings[1]
    assert "4 frames/s measured" in radar_warnings[0] and "nominal rate is 8" in radar_warnings[0]


def test_a_header_clock_on_messages_without_header_is_refused(tmp_path):
    recording = write_json_mcap(tmp_path / "rig.mcap", np.zeros((4, 2), np.uint8), stamp_key="logged")
    path = tmp_path / "map.toml"
    path.write_text('task = "floor"\nlabel = "tiles"\nclock = "header"\n[sensors.radar]\ntopic = "/radar"\nfield = "power"\nfps = 8\n')
    refused(["session", "import", recording, "--map", path, "--out", tmp_path / "s"], ["no header stamp", "log_time"])


LIDAR_ONLY = 'task = "floor"\nlabel = "tiles"\nclock = "header"\n[sensors.lidar]\ntopic = "/lidar/points"\nfield = "z"\nfps = 17\n'


def test_a_cloud_declaring_more_points_than_its_bytes_is_refused_or_skipped(tmp_path):
    bag = write_lying_cloud_bag(tmp_path / "liar")
    (tmp_path / "map.toml").write_text(LIDAR_ONLY)
    refused(["session", "import", bag, "--map", tmp_path / "map.toml", "--out", tmp_path / "s"], ["message 5", "600 x 1600"])
    report = import_recording(bag, load_map(tmp_path / "map.toml"), tmp_path / "s", partial=True)
    assert verify(report.session) == [] and report.frames == {"lidar": 19}
    assert "1 of 20 messages skipped, they do not decode or hold no frame (first: message 5" in report.warnings[0]


def test_a_chunk_declaring_a_huge_size_is_damage_not_an_allocation(tmp_path):
    recording = write_protobuf_mcap(tmp_path / "rig.mcap", lidar_mm(17, shape=(4, 4)), radar_power(8, shape=(2, 2)))
    data = bytearray(recording.read_bytes())
    at = first_chunk_offset(data) + 1 + 8 + 16  # opcode, record length, message start and end times
    data[at : at + 8] = (1 << 40).to_bytes(8, "little")
    recording.write_bytes(bytes(data))
    path = tmp_path / "map.toml"
    path.write_text('task = "floor"\nlabel = "tiles"\nclock = "header"\n[sensors.lidar]\ntopic = "/depth"\nfps = 17\n')
    refused(["session", "import", recording, "--map", path, "--out", tmp_path / "s"], ["rig.mcap", "declares 1,099,511,627,776 bytes"])


def test_a_ros1_bag_imports_with_the_types_it_embeds(tmp_path):
    lidar = lidar_mm(2 * LIDAR_FPS, shape=(6, 8))
    bag = write_ros1_bag(tmp_path / "rig.bag", lidar)
    (tmp_path / "map.toml").write_text(LIDAR_ONLY)
    report = import_recording(bag, load_map(tmp_path / "map.toml"), tmp_path / "s")
    session = Session(report.session)
    assert verify(report.session) == [] and session.record.imported["format"] == "rosbag1"
    assert np.array_equal(session.frames("lidar")[:], stored_lidar(lidar))
    assert np.array_equal(session.stamps_ns("lidar"), stamps(len(lidar), LIDAR_FPS))
