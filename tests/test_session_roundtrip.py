"""The session writer and reader agree on the layout, and windows index it."""

import numpy as np

from saeda_collect.config import simulated_rig
from saeda_collect.devices.base import Frame, SensorInfo
from saeda_collect.session.reader import Session
from saeda_collect.session.writer import SessionWriter
from saeda_collect.windows import WindowParams, compute_windows


def _info(shape, fps, dtype):
    return SensorInfo("sim", "0", "0", shape, dtype, fps, "arrival")


def test_written_frames_read_back_and_window(tmp_path):
    infos = {"radar": _info((4, 5), 8.0, "uint8"), "lidar": _info((3, 6), 17.0, "uint16")}
    writer = SessionWriter(tmp_path, rig=simulated_rig(), sensors=infos, task="floor", label="tiles")
    t0 = writer.attrs["clock"]["start_monotonic_ns"]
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
