"""The reading API: window table, window frames (slices), sessions duck-typed like Session; in a folder and on S3."""

import math

import numpy as np
import pytest
from dataset_helpers import build_dataset

from saeda_collect.dataset import open_version
from saeda_collect.session.reader import Session


@pytest.mark.slow
def test_window_table_frames_and_sessions(tmp_path, dataset_at):
    path, sessions = build_dataset(tmp_path, ["tiles", "leather"], seconds=20, at=dataset_at("ds"))
    v = open_version(f"{path}@1.0.0")
    assert v.version == "1.0.0" and v.task.name == "floor" and set(v.stats) == {"lidar", "radar"}
    table = v.window_table()
    expected = ["session_id", "window", "start_s", "end_s", "label", "target", "labelled", "mixed", "split", "low_quality"]
    expected += [f"{s}_{c}" for s in ("lidar", "radar") for c in ("start", "stop", "coverage")]
    assert list(table.columns) == expected
    assert table["target"].isna().all() and not table["low_quality"].any() and table["labelled"].all()
    for path_ in sessions:
        original = Session(path_)
        sid = original.session_id
        inside = v.session(sid)
        assert inside.sensors == original.sensors and inside.label == original.label and inside.start_ns == original.start_ns
        assert inside.fps("lidar") == 17.0 and inside.n_frames("radar") == original.n_frames("radar")
        np.testing.assert_array_equal(inside.seconds("lidar"), original.seconds("lidar"))
        np.testing.assert_array_equal(inside.counter("radar"), original.counter("radar"))
        assert inside.record.stats == original.record.stats and inside.events == original.events
        row = table[table.session_id == sid].iloc[0]
        frames = v.window_frames(sid, int(row.window))
        np.testing.assert_array_equal(frames["lidar"], original.frames("lidar")[row.lidar_start : row.lidar_stop])
        np.testing.assert_array_equal(frames["radar"], original.frames("radar")[row.radar_start : row.radar_stop])
        assert [w.id for w in v.windows(sid)] == list(range(5))


@pytest.mark.slow
def test_regression_targets(tmp_path):
    path, _ = build_dataset(tmp_path, ["240", "1000"], seconds=12, task="sandpaper")
    table = open_version(f"{path}@1.0.0").window_table()
    assert set(zip(table.label, table.target, strict=True)) <= {("240", 30.0), ("1000", 9.2)}
    assert not any(math.isnan(t) for t in table.target)


@pytest.mark.slow
def test_the_frames_cache_gives_the_same_windows_keyed_by_the_versions_content(tmp_path, monkeypatch, dataset_at):
    from saeda_collect.dataset import frames_cache, tag_version
    from saeda_collect.dataset.labels import open_label_target
    from saeda_collect.labels import LabelRequest, set_labels

    path, _ = build_dataset(tmp_path, ["tiles", "leather"], seconds=20, at=dataset_at("ds"))
    plain, cached = open_version(f"{path}@1.0.0"), open_version(f"{path}@1.0.0", frames_cache=tmp_path / "cache")
    for sid in plain.sessions():
        for w in range(5):
            a, b = plain.window_frames(sid, w), cached.window_frames(sid, w)
            assert a.keys() == b.keys() and all(np.array_equal(a[s], b[s]) for s in a)
            assert all(not b[s].flags.writeable for s in b)  # views of the read-only map
    entries = sorted(p.relative_to(tmp_path / "cache") for p in (tmp_path / "cache").rglob("*.npy"))
    assert len(entries) == 4 and {e.parts[0] for e in entries} == {plain.snapshot_id} and not list((tmp_path / "cache").rglob("*.partial"))
    with monkeypatch.context() as patched:
        patched.setattr(frames_cache, "batches", lambda *a: pytest.fail("decoded again"))
        again = open_version(f"{path}@1.0.0", frames_cache=tmp_path / "cache")
        assert np.array_equal(again.window_frames(plain.sessions()[0], 2)["lidar"], plain.window_frames(plain.sessions()[0], 2)["lidar"])
    target = open_label_target(str(path))
    set_labels(target, [LabelRequest("leather", session_id=target.session_ids()[0], window=1)], "ana")
    tag_version(path, "1.1.0", "one label")
    newer = open_version(f"{path}@1.1.0", frames_cache=tmp_path / "cache")
    newer.window_frames(newer.sessions()[0], 0)
    assert {p.name for p in (tmp_path / "cache").iterdir()} == {plain.snapshot_id, newer.snapshot_id}  # a new snapshot, a new entry
