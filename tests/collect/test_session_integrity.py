"""Damaged sessions are found by `session verify` and refused by `dataset add`, naming what is wrong."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import zarr
from bombs import traced_peak
from cli_checks import refused
from model_datasets import make_session
from session_codecs import write_with_previous_codecs
from typer.testing import CliRunner

from saeda_collect.cli.main import app
from saeda_collect.dataset import add_sessions, init_dataset
from saeda_collect.dataset.reader import open_version
from saeda_collect.errors import DatasetError, SaedaError
from saeda_collect.session import chunks as session_chunks
from saeda_collect.session import writer as session_writer
from saeda_collect.session.reader import Session
from saeda_collect.session.repair import chunk_file
from saeda_collect.session.verify import verify

runner = CliRunner()


@pytest.fixture(scope="module")
def pristine(tmp_path_factory) -> Path:
    return make_session(tmp_path_factory.mktemp("sessions"), "tiles", 6.0, seed=1)


@pytest.fixture
def session(pristine, tmp_path) -> Path:
    return Path(shutil.copytree(pristine, tmp_path / pristine.name))


def chunk_path(session: Path, sensor: str, name: str, index: int) -> Path:
    array = zarr.open_array(session / sensor / name, mode="r")
    return chunk_file(array, session / sensor / name, index)


def flip_byte(path: Path, offset: int) -> None:
    data = bytearray(path.read_bytes())
    data[offset] ^= 0x01
    path.write_bytes(bytes(data))


@pytest.mark.parametrize(("sensor", "name"), [("lidar", "frames"), ("radar", "frames"), ("radar", "stamps_ns")])
@pytest.mark.slow
def test_verify_names_the_chunk_whose_bytes_changed(session, sensor, name):
    assert verify(session) == []
    flip_byte(chunk_path(session, sensor, name, 2), 10)
    problems = verify(session)
    assert len(problems) == 1 and problems[0].startswith(f"{sensor}/{name}: chunk 2 ") and "damaged" in problems[0]
    result = runner.invoke(app, ["session", "verify", str(session)])
    assert result.exit_code != 0 and f"{sensor}/{name}: chunk 2" in result.output


def test_every_array_of_a_new_session_carries_a_checksum(session):
    for sensor in ("lidar", "radar"):
        for name in ("frames", "stamps_ns", "counter"):
            codecs = json.loads((session / sensor / name / "zarr.json").read_text())["codecs"]
            assert codecs[-1]["name"] == "crc32c"


def test_a_session_without_checksums_still_reads_and_verifies(tmp_path, monkeypatch):
    """Sessions written before schema 1.2 have no crc32c codec: they read as before."""
    monkeypatch.setattr(session_chunks, "BYTE_COMPRESSORS", session_chunks.BYTE_COMPRESSORS[:-1])
    monkeypatch.setattr(session_chunks, "WIDE_COMPRESSORS", session_chunks.WIDE_COMPRESSORS[:-1])
    monkeypatch.setattr(session_writer, "COLUMN_COMPRESSORS", ())
    monkeypatch.setattr(session_writer, "COUNTER_COMPRESSORS", ())
    path = make_session(tmp_path, "tiles", 3.0, seed=2)
    for name in ("frames", "stamps_ns", "counter"):
        codecs = json.loads((path / "lidar" / name / "zarr.json").read_text())["codecs"]
        assert all(c["name"] != "crc32c" for c in codecs), name
    assert verify(path) == [] and Session(path).frames("lidar").shape[0] == 51


def test_a_session_in_the_previous_codecs_still_reads_verifies_and_enters_a_dataset(tmp_path, monkeypatch):
    """Sessions written before the lidar frames were stored transposed (blosc lidar, zstd-3 radar)."""
    from saeda_collect.dataset import tag_version

    with monkeypatch.context() as m:
        write_with_previous_codecs(m)
        old = make_session(tmp_path / "old", "tiles", 3.0, seed=2)
    new = make_session(tmp_path / "new", "tiles", 3.0, seed=2)

    def names(path):
        return [c["name"] for c in json.loads((path / "lidar" / "frames" / "zarr.json").read_text())["codecs"]]

    assert names(old) == ["bytes", "blosc", "crc32c"] and names(new) == ["transpose", "bytes", "blosc", "crc32c"]
    assert verify(old) == []
    for sensor in ("lidar", "radar"):
        np.testing.assert_array_equal(Session(old).frames(sensor)[:], Session(new).frames(sensor)[:])
    ds = dataset(tmp_path)
    add_sessions(ds, [old])
    tag_version(ds, "1.0.0", "a session in the previous codecs")
    frames = open_version(f"{ds}@1.0.0").session(Session(old).session_id).frames("lidar")
    np.testing.assert_array_equal(frames[:], Session(new).frames("lidar")[:])


def dataset(tmp_path: Path) -> Path:
    path = tmp_path / "ds"
    init_dataset(path, "floor")
    return path


def sessions_in(path: Path) -> list[str]:
    from saeda_collect.dataset.repo import open_root, read_dataset

    return sorted(read_dataset(open_root(path), str(path)).sessions)


def test_add_refuses_a_session_with_a_damaged_chunk_and_adds_nothing(session, pristine, tmp_path):
    ds = dataset(tmp_path)
    flip_byte(chunk_path(session, "lidar", "frames", 1), 20)
    with pytest.raises(DatasetError, match=r"lidar/frames is damaged"):
        add_sessions(ds, [session])
    assert sessions_in(ds) == []
    add_sessions(ds, [pristine])  # the dataset is still usable
    assert sessions_in(ds) == [Session(pristine).session_id]


def remove_chunk(session: Path) -> None:
    chunk_path(session, "lidar", "frames", 1).unlink()


def wrong_label(session: Path) -> None:
    doc = json.loads((session / "zarr.json").read_text())
    doc["attributes"]["label"] = "lava"
    (session / "zarr.json").write_text(json.dumps(doc))


def stamps_backwards(session: Path) -> None:
    stamps = zarr.open_array(session / "radar" / "stamps_ns", mode="r+")
    values = stamps[:]
    values[5] = values[3]
    stamps[:] = values


def fewer_frames_than_stamps(session: Path) -> None:
    frames = zarr.open_array(session / "radar" / "frames", mode="r+")
    frames.resize((frames.shape[0] - 8, *frames.shape[1:]))


@pytest.mark.parametrize(
    ("damage", "reason"),
    [
        (remove_chunk, "lidar/frames: chunk 1 of 6 missing"),
        (wrong_label, "label 'lava' is not in task 'floor'"),
        (stamps_backwards, "radar/stamps_ns: not strictly increasing at frame 5"),
        (fewer_frames_than_stamps, "radar/stamps_ns: 48 entries but frames has 40"),
    ],
)
@pytest.mark.slow
def test_add_refuses_what_verify_rejects_with_the_reason(session, tmp_path, damage, reason):
    ds = dataset(tmp_path)
    damage(session)
    assert any(reason in p for p in verify(session))
    result = runner.invoke(app, ["dataset", "add", str(ds), str(session)])
    assert result.exit_code != 0 and reason in result.output and "Traceback" not in result.output
    assert len(result.output.strip().splitlines()) == 1
    assert sessions_in(ds) == []


def test_frames_read_from_the_dataset_are_checked_too(pristine, tmp_path):
    """The dataset keeps each chunk's stored bytes, checksum included: a byte flipped in
    the dataset's own copy fails the read instead of returning wrong frames."""
    from saeda_collect.dataset import tag_version

    ds = dataset(tmp_path)
    add_sessions(ds, [pristine])
    tag_version(ds, "1.0.0", "one session")
    frames = open_version(f"{ds}@1.0.0").session(Session(pristine).session_id).frames("lidar")
    assert frames.metadata.codecs[-1].to_dict()["name"] == "crc32c"
    assert np.array_equal(frames[:], Session(pristine).frames("lidar")[:])
    largest = max((ds / "chunks").iterdir(), key=lambda f: f.stat().st_size)  # a lidar frames chunk
    flip_byte(largest, 100)
    frames = open_version(f"{ds}@1.0.0").session(Session(pristine).session_id).frames("lidar")
    with pytest.raises(ValueError, match="checksum"):
        frames[:]


def mark_recording(session: Path) -> None:
    doc = json.loads((session / "zarr.json").read_text())
    doc["attributes"]["status"] = "recording"
    (session / "zarr.json").write_text(json.dumps(doc))


def test_repair_and_readers_refuse_a_link_out_of_the_session_and_leave_its_target_alone(session, pristine, tmp_path):
    """A killed session whose lidar/frames links to another session's frames: repair
    used to resize through the link and delete most of the other session's chunks."""
    other = Path(shutil.copytree(pristine, tmp_path / "other"))
    before = sorted(p.relative_to(other) for p in other.rglob("*"))
    shutil.rmtree(session / "lidar" / "frames")
    (session / "lidar" / "frames").symlink_to(other / "lidar" / "frames", target_is_directory=True)
    mark_recording(session)
    result = runner.invoke(app, ["session", "repair", str(session)])
    assert result.exit_code != 0 and "lidar/frames is a symbolic link" in result.output
    assert len(result.output.strip().splitlines()) == 1
    assert sorted(p.relative_to(other) for p in other.rglob("*")) == before and verify(other) == []
    assert any("symbolic link" in p for p in verify(session))
    with pytest.raises(SaedaError, match="symbolic link"):
        add_sessions(dataset(tmp_path), [session])


def test_review_refuses_to_replace_a_file_unless_forced(pristine, tmp_path):
    out = tmp_path / "mine.h5"
    out.write_bytes(b"precious")
    result = runner.invoke(app, ["review", str(pristine), "--out", str(out)])
    assert result.exit_code != 0 and "already exists; pass --force" in result.output
    assert out.read_bytes() == b"precious"
    forced = runner.invoke(app, ["review", str(pristine), "--out", str(out), "--force"])
    assert forced.exit_code == 0, forced.output
    assert out.read_bytes()[:4] == b"RRF2" and not list(tmp_path.glob(".*partial"))


def test_a_pack_killed_midway_leaves_no_file_under_its_name(pristine, tmp_path, monkeypatch):
    """A failure while packing (here: the store's copy raises, as a full disk would)
    leaves neither the pack nor a partial file, so a re-run succeeds."""
    from saeda_collect.dataset import pack as pack_module
    from saeda_collect.dataset import tag_version
    from saeda_collect.dataset.pack import pack_version

    ds = dataset(tmp_path)
    add_sessions(ds, [pristine])
    tag_version(ds, "1.0.0", "one session")
    out = tmp_path / "ds.zarr.zip"

    async def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    with monkeypatch.context() as m:
        m.setattr(pack_module, "_copy_keys", full_disk)
        with pytest.raises(OSError, match="No space"):
            pack_version(f"{ds}@1.0.0", out)
    assert sorted(p.name for p in tmp_path.iterdir() if "zip" in p.name) == []
    assert pack_version(f"{ds}@1.0.0", out).is_file() and out.is_file()


def claim_rows(session: Path, rows: int) -> None:
    for name in ("frames", "stamps_ns", "counter"):
        meta = session / "radar" / name / "zarr.json"
        doc = json.loads(meta.read_text())
        doc["shape"][0] = rows
        meta.write_text(json.dumps(doc))


def stretch_clock(session: Path) -> None:
    doc = json.loads((session / "zarr.json").read_text())
    doc["attributes"]["clock"]["stop_monotonic_ns"] = doc["attributes"]["clock"]["start_monotonic_ns"] + 10**18
    (session / "zarr.json").write_text(json.dumps(doc))


@pytest.mark.parametrize(
    ("damage", "reason"),
    [(lambda s: claim_rows(s, 10**12), "radar/frames: chunk 6 of 125000000000 missing"), (stretch_clock, "clock spans 1e+09 s")],
)
def test_claims_beyond_the_data_are_refused_without_reading_them(session, tmp_path, damage, reason):
    """Declared shapes of 10^12 rows, or a clock of 10^18 ns, made verify and add run
    for minutes (reading what the shape claims, windowing the span)."""
    damage(session)
    problems = verify(session)
    assert any(reason in p for p in problems), problems
    with pytest.raises(SaedaError, match=re.escape(reason)):
        add_sessions(dataset(tmp_path), [session])


def claim_stamps(session: Path, rows: int) -> None:
    """The probe's edit: only the lidar's stamps array claims `rows` (10**12 int64 stamps: 7.28 TiB)."""
    meta = session / "lidar" / "stamps_ns" / "zarr.json"
    doc = json.loads(meta.read_text())
    doc["shape"][0] = rows
    meta.write_text(json.dumps(doc))


@pytest.mark.parametrize("rows", [10**12, 3 * 10**8])
@pytest.mark.parametrize("command", [["session", "info"], ["session", "windows"], ["review"]], ids=["info", "windows", "review"])
def test_every_session_reader_refuses_a_claimed_shape_in_one_line_without_reading_it(session, tmp_path, rows, command):
    """`session info` at 3*10**8 stamps used 5.1 GB for 128 s, then MemoryError; at 10**12
    info, windows and review gave 83-86-line tracebacks. They now run verify's structural check."""
    claim_stamps(session, rows)
    args = [*command, session, *(["--out", tmp_path / "x.rrd"] if command == ["review"] else [])]
    _, peak = traced_peak(lambda: refused(args, [str(session), "lidar/stamps_ns", f"{rows} entries"]))
    assert peak < 16 << 20, peak
    assert not (tmp_path / "x.rrd").exists()


@pytest.mark.parametrize(
    "metadata",
    [
        b"{not json",
        b"{}",
        b"[]",
        b'{"zarr_format": 3, "node_type": "array"}',
        b'{"zarr_format": 3, "node_type": "group", "attributes": 5}',
        b"\xff\xfe\x00",
    ],
)
@pytest.mark.slow
def test_a_broken_zarr_json_is_one_line_everywhere_and_list_shows_the_good_sessions(session, pristine, tmp_path, metadata):
    (session / "zarr.json").write_bytes(metadata)
    for command in ("verify", "repair", "info"):
        result = runner.invoke(app, ["session", command, str(session)])
        assert result.exit_code != 0 and "Traceback" not in result.output, (command, result.output)
        assert str(session) in result.output and len(result.output.strip().splitlines()) == 1, (command, result.output)
    shutil.copytree(pristine, tmp_path / "good")
    listed = runner.invoke(app, ["session", "list", str(tmp_path)])
    assert listed.exit_code == 0 and "Traceback" not in listed.output
    assert "complete" in listed.output and "unreadable" in listed.output  # the good one beside the broken one


@pytest.mark.parametrize(("option", "value"), [("--note", "wet\x1b[31m patch"), ("--operator", "ana\nforged line")])
def test_capture_refuses_control_characters_in_its_note_and_operator(tmp_path, option, value):
    result = runner.invoke(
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
            option,
            value,
        ],
    )
    assert result.exit_code != 0 and "control character" in result.output and option.strip("-") in result.output
    assert not any(tmp_path.iterdir())  # no session started
