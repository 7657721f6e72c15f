"""The session writer and reader agree on the layout, and windows index it."""

import numpy as np
import pytest

from saeda_collect.config import simulated_rig
from saeda_collect.devices.base import Frame, SensorInfo
from saeda_collect.session.reader import Session
from saeda_collect.session.writer import GROW_CHUNKS, SessionWriter
from saeda_collect.windows import WindowParams, compute_windows


def _info(shape, fps, dtype):
    return SensorInfo("sim", "0", "0", shape, dtype, fps, "arrival")


def test_written_frames_read_back_and_window(tmp_path):
    infos = {"radar": _info((4, 5), 8.0, "uint8"), "lidar": _info((3, 6), 17.0, "uint16")}
    writer = SessionWriter(tmp_path, rig=simulated_rig(), sensors=infos, task="floor", label="tiles")
    t0 = writer.record.clock.start_monotonic_ns
    rng = np.random.default_rng(0)
    sent = {"radar": [], "lidar": []}
    for name, info in infos.items():
        n = int(info.fps * 12)  # 12 s
        for i in range(n):
            data = rng.integers(0, 200, info.shape).astype(info.dtype)
            sent[name].append(data)
            writer.add(name, Frame(data, t0 + int(i * 1e9 / info.fps), i))
    path = writer.close()

    session = Session(path)
    assert session.status == "complete"
    for name in infos:
        assert session.n_frames(name) == len(sent[name])
        np.testing.assert_array_equal(session.frames(name)[:], np.stack(sent[name]))
        assert np.all(np.diff(session.stamps_ns(name)) > 0)
        np.testing.assert_array_equal(session.counter(name), np.arange(len(sent[name])))
    windows = compute_windows(session, WindowParams())
    # Span 0 .. 11.875 s (radar's last frame): windows start at 0, 3, 6 (6 + 5 = 11 <= 11.875).
    assert [w.start_s for w in windows] == [0.0, 3.0, 6.0]
    assert windows[0].spans["radar"].stop - windows[0].spans["radar"].start == 40
    assert windows[0].spans["lidar"].stop - windows[0].spans["lidar"].start == 85
    assert not any(w.low_quality for w in windows)


def test_all_zero_chunks_are_on_disk_and_close_sets_exact_shapes(tmp_path):
    from saeda_collect.session.repair import chunks_on_disk

    infos = {"lidar": _info((3, 4), 5.0, "uint16")}
    writer = SessionWriter(tmp_path, rig=simulated_rig(), sensors=infos, task="floor", label="tiles")
    t0 = writer.record.clock.start_monotonic_ns
    for i in range(12):  # two whole chunks of 5 and a partial one of 2
        writer.add("lidar", Frame(np.zeros((3, 4), "uint16"), t0 + 1 + i * 200_000_000, i))
    assert writer.frames_written("lidar") == 10
    assert writer.root["lidar/frames"].shape[0] == GROW_CHUNKS * 5  # grown GROW_CHUNKS chunks at the first one
    session = Session(writer.close())
    for name in ("frames", "stamps_ns", "counter"):
        array = session.array("lidar", name)
        assert array.shape[0] == 12
        assert chunks_on_disk(array, session.path / "lidar" / name) == 3  # zero frames were written, not skipped
    assert session.stats("lidar").frames == 12


@pytest.mark.parametrize("refused", ["frames/c/", "counter/c/"])  # the first file of a flush, or the last
def test_a_failed_chunk_write_rolls_back_and_the_session_still_closes(tmp_path, monkeypatch, refused):
    import errno

    from saeda_collect.session import chunks
    from saeda_collect.session.repair import chunk_file
    from saeda_collect.session.verify import verify
    from saeda_collect.session.writer import ChunkWriteError

    infos = {"lidar": _info((2, 2), 4.0, "uint8")}
    writer = SessionWriter(tmp_path, rig=simulated_rig(), sensors=infos, task="floor", label="tiles")
    t0 = writer.record.clock.start_monotonic_ns
    monkeypatch.setattr("saeda_collect.session.writer.BATCH_SPAN_NS", 0)  # flush every whole chunk

    def frame(i):
        return Frame(np.full((2, 2), i, "uint8"), t0 + 1 + i, i)

    for i in range(8):
        writer.add("lidar", frame(i))
    real_write = chunks.write_file

    def full_for(path, data):
        if refused in str(path):
            raise OSError(errno.ENOSPC, "No space left on device")
        real_write(path, data)

    monkeypatch.setattr(chunks, "write_file", full_for)
    with pytest.raises(ChunkWriteError, match="No space left"):
        for i in range(8, 12):
            writer.add("lidar", frame(i))
    with pytest.raises(ChunkWriteError):
        writer.add("lidar", frame(12))  # a failed writer takes nothing more
    monkeypatch.undo()
    session = Session(writer.close())
    assert session.n_frames("lidar") == 8 and verify(session.path) == []
    np.testing.assert_array_equal(session.counter("lidar"), np.arange(8))
    for name in ("frames", "stamps_ns", "counter"):  # the refused flush's other chunks are gone too
        array = session.array("lidar", name)
        assert not chunk_file(array, session.path / "lidar" / name, 2).exists()
    assert not list(session.path.rglob("*.partial"))


def test_frames_far_faster_than_real_time_are_written_several_chunks_at_once(tmp_path):
    from saeda_collect.session import writer as writer_module

    infos = {"lidar": _info((2, 3), 10.0, "uint8")}
    writer = SessionWriter(tmp_path, rig=simulated_rig(), sensors=infos, task="floor", label="tiles")
    t0 = writer.record.clock.start_monotonic_ns
    batch = writer_module.MAX_BATCH_CHUNKS * 10
    for i in range(batch - 1):  # 1 ms apart: 100x real time
        writer.add("lidar", Frame(np.full((2, 3), i % 250, "uint8"), t0 + 1 + i * 1_000_000, i))
    assert writer.frames_written("lidar") == 0  # buffered: spans 0.16 s, fewer than a batch
    writer.add("lidar", Frame(np.zeros((2, 3), "uint8"), t0 + batch * 1_000_000, batch - 1))
    assert writer.frames_written("lidar") == batch  # one flush of MAX_BATCH_CHUNKS chunks
    session = Session(writer.close())
    np.testing.assert_array_equal(session.counter("lidar"), np.arange(batch))


def test_a_backdated_writer_stamps_a_recording_written_faster_than_real_time(tmp_path):
    from saeda_collect.session.verify import verify

    radar = _info((4, 5), 8.0, "uint8")
    writer = SessionWriter(tmp_path, rig=simulated_rig(), sensors={"radar": radar}, task="floor", label="tiles")
    t0 = writer.backdate(10.0)
    for i in range(80):  # 10 s at 8 fps, written at once
        writer.add("radar", Frame(np.zeros(radar.shape, np.uint8), t0 + int(i * 1e9 / 8), i))
    assert verify(writer.close()) == []
