"""Splits: by session where classes have enough sessions, else by time block; never leaking frames."""

import itertools

import numpy as np
import pytest
from dataset_helpers import build_dataset

from saeda_collect.dataset import SplitParams, open_version
from saeda_collect.dataset.splits import SplitInput, assign_splits
from saeda_collect.windows import SensorSpan, Window


def _windows(n: int, fps: float = 10.0) -> list[Window]:
    """Windows of 5 s every 3 s, as compute_windows makes them, on a frame index at `fps`."""
    out = []
    for i in range(n):
        start, end = 3.0 * i, 3.0 * i + 5.0
        out.append(Window(i, start, end, {"lidar": SensorSpan(int(start * fps), int(end * fps), 1.0)}, False, ()))
    return out


def _frames(window: Window) -> set[int]:
    span = window.spans["lidar"]
    return set(range(span.start, span.stop))


def _assert_no_leak(items, splits):
    for item in items:
        for (wa, sa), (wb, sb) in itertools.combinations(zip(item.windows, splits[item.session_id], strict=True), 2):
            if "dropped" not in (sa, sb) and sa != sb:
                assert not _frames(wa) & _frames(wb), f"windows {wa.id} ({sa}) and {wb.id} ({sb}) share frames"


def test_block_splits_for_one_session_per_class_leak_no_frames():
    items = [SplitInput(f"s{label}", label, _windows(98)) for label in "abcdefgh"]  # 5 min each
    splits, summary = assign_splits(items, SplitParams(seed=3))
    _assert_no_leak(items, splits)
    assert set(summary["modes"].values()) == {"block"}
    for item in items:
        kept = {s for s in splits[item.session_id] if s != "dropped"}
        assert kept == {"train", "val", "test"}  # every class in every split
    dropped = sum(s.count("dropped") for s in splits.values())
    assert summary["dropped_windows"] == dropped > 0
    assert sum(summary["windows"].values()) + dropped == 8 * 98
    again, _ = assign_splits(items, SplitParams(seed=3))
    other, _ = assign_splits(items, SplitParams(seed=4))
    assert again == splits and other != splits  # seeded


def test_session_splits_when_every_class_has_three_sessions():
    items = [SplitInput(f"{label}{i}", label, _windows(10)) for label in "ab" for i in range(4)]
    splits, summary = assign_splits(items, SplitParams())
    assert summary["modes"] == {"a": "session", "b": "session"} and summary["dropped_windows"] == 0
    for label in "ab":
        per_session = [set(splits[f"{label}{i}"]) for i in range(4)]
        assert all(len(s) == 1 for s in per_session)  # a whole session in one split
        assert set().union(*per_session) == {"train", "val", "test"}  # stratified


@pytest.mark.slow
def test_stored_splits_and_train_stats(tmp_path):
    path, _ = build_dataset(tmp_path, ["tiles", "leather"], seconds=40)
    v = open_version(f"{path}@1.0.0")
    table = v.window_table()
    assert set(table["split"]) == {"train", "val", "test"}
    for sid in v.sessions():
        rows = table[table.session_id == sid]
        for (_, a), (_, b) in itertools.combinations(rows.iterrows(), 2):
            if a.split != b.split:
                for sensor in ("lidar", "radar"):
                    assert a[f"{sensor}_stop"] <= b[f"{sensor}_start"] or b[f"{sensor}_stop"] <= a[f"{sensor}_start"]
    # Statistics: recompute over the unique frames of the train windows, valid pixels only.
    frames = []
    for sid in v.sessions():
        rows = table[(table.session_id == sid) & (table.split == "train")]
        index = sorted({i for _, r in rows.iterrows() for i in range(r.lidar_start, r.lidar_stop)})
        frames.append(v.session(sid).frames("lidar")[:][index])
    pixels = np.concatenate(frames).ravel()
    pixels = pixels[pixels < 65300].astype(float)
    stats = v.stats["lidar"]
    assert stats.n_pixels == pixels.size
    np.testing.assert_allclose(
        [stats.mean, stats.std, stats.min, stats.max], [pixels.mean(), pixels.std(), pixels.min(), pixels.max()], rtol=1e-9
    )
    assert abs(stats.q50 - np.quantile(pixels, 0.5)) <= 1
    assert abs(stats.q99 - np.quantile(pixels, 0.99)) <= 1


@pytest.mark.slow
def test_block_edges_drop_at_most_a_tenth_of_a_session_of_a_minute_or_more():
    """Six sessions of 20-30 s once lost 43% of their windows at block edges. Edges now
    sit at window starts and the block count keeps the worst case (every edge between
    two splits) within 10% from 63 s on (19 windows of a 60 s session lose 2)."""
    for n_windows in (20, 33, 60, 98):  # 63 s, 1.7 min, 3 min, 5 min of 5 s windows every 3 s
        for seed in range(12):
            items = [SplitInput(f"s{label}", label, _windows(n_windows)) for label in "abc"]
            splits, summary = assign_splits(items, SplitParams(seed=seed))
            _assert_no_leak(items, splits)
            for item in items:
                assert {s for s in splits[item.session_id] if s != "dropped"} == {"train", "val", "test"}
                assert splits[item.session_id].count("dropped") <= 0.10 * n_windows, (n_windows, seed)


@pytest.mark.slow
def test_no_block_is_emptied_by_its_edges_so_a_short_session_keeps_train_windows():
    """Five windows in three blocks of 2, 1 and 2 left the middle block nothing (its
    window straddles the next edge): a 20 s session could lose every train window, and
    a dataset of two such sessions had no train statistics (a flaky test found it)."""
    for n_windows in range(3, 20):
        for seed in range(30):
            items = [SplitInput(f"s{label}", label, _windows(n_windows)) for label in "abc"]
            splits, _ = assign_splits(items, SplitParams(seed=seed))
            _assert_no_leak(items, splits)
            for item in items:
                assert "train" in splits[item.session_id], (n_windows, seed, splits[item.session_id])
                if n_windows >= 5:  # room for three blocks that each keep a window
                    assert {s for s in splits[item.session_id] if s != "dropped"} == {"train", "val", "test"}, (n_windows, seed)


@pytest.mark.parametrize("n", [19, 33, 98])  # sessions of 60 s, 100 s and 5 min
def test_block_sizes_follow_the_split_fractions_however_few_blocks_a_session_has(n):
    items = [SplitInput(f"s{label}", label, _windows(n)) for label in "abcdefgh"]
    splits, summary = assign_splits(items, SplitParams(seed=3))
    kept = sum(summary["windows"].values())
    share = {name: summary["windows"][name] / kept for name in ("train", "val", "test")}
    assert abs(share["train"] - 0.7) < 0.08 and min(share["val"], share["test"]) > 0.05, share  # not a third each
    _assert_no_leak(items, splits)
