"""The review recording, read back with Rerun's own reader: frames, pairing, windows, stats."""

from __future__ import annotations

from itertools import pairwise

import numpy as np
import pytest
from review_sessions import (
    INVALID_CODES,
    LIDAR,
    RADAR,
    blueprint_components,
    blueprint_views,
    lidar_frame,
    make_session,
    radar_frame,
    read_rrd,
)

from saeda_collect.errors import LabelError
from saeda_collect.labels import LabelRequest, set_labels
from saeda_collect.labels.session_store import SessionLabels
from saeda_collect.review import ViewerError, check_viewer_can_start, open_review, pair_nearest, write_review
from saeda_collect.review.recording import colormap_power
from saeda_collect.review.segments import assign_lanes
from saeda_collect.session.reader import Session
from saeda_collect.windows import window_at


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    """A 12 s session with nothing wrong, and its review."""
    root = tmp_path_factory.mktemp("clean")
    path = make_session(root)
    return path, read_rrd(write_review(open_review(path), root / "review.rrd"))


@pytest.fixture(scope="module")
def troubled(tmp_path_factory):
    """A session with a lidar unplug 4.0..5.5 s and two radar frames lost on the device."""
    root = tmp_path_factory.mktemp("troubled")
    path = make_session(root, lidar_gap=(4.0, 5.5), radar_lost=(10, 11))
    return path, read_rrd(write_review(open_review(path), root / "review.rrd"))


def test_pair_nearest_picks_nearest_within_slop():
    own = np.array([0.0, 0.1, 0.5, 1.0])
    other = np.array([0.02, 0.09, 0.2, 0.95])
    p = pair_nearest(own, other, slop_s=0.06)
    np.testing.assert_array_equal(p.partner, [0, 1, -1, 3])
    np.testing.assert_array_equal(p.nearest, [0, 1, 2, 3])  # 0.5 is nearest 0.2 (0.3 away) but beyond the slop
    np.testing.assert_allclose(p.offset_s[[0, 1, 3]], [0.02, -0.01, -0.05])
    assert np.isnan(p.offset_s[2]) and p.n_paired == 3
    assert pair_nearest(own, np.array([]), 0.1).n_paired == 0


def test_frames_on_one_timeline_with_frame_indices(clean):
    path, rec = clean
    session = Session(path)
    for sensor in ("radar", "lidar"):
        image = rec[f"{sensor}/image"]
        n = session.n_frames(sensor)
        assert len(image.rows["session_time"]) == n == int(12 * session.fps(sensor))
        np.testing.assert_array_equal(image.rows["session_time"], session.stamps_ns(sensor) - session.start_ns)
        np.testing.assert_array_equal(image.rows[f"{sensor}_frame"], np.arange(n))


def test_lidar_depth_in_mm_with_invalid_codes_masked(clean):
    _, rec = clean
    depth = rec["lidar/image"]
    assert depth.static["DepthImage:meter"] == [1000.0]
    fmt = depth.static["DepthImage:format"][0]
    assert (fmt["height"], fmt["width"]) == LIDAR.shape
    frame = np.frombuffer(bytes(depth.values("DepthImage:buffer")[7]), dtype=np.uint16).reshape(LIDAR.shape)
    expected = lidar_frame(7, LIDAR.shape)
    assert np.all(frame[0, : len(INVALID_CODES)] == 0)  # DepthImage's "no depth"
    np.testing.assert_array_equal(frame[1:], expected[1:])


def test_radar_power_colormapped(clean):
    _, rec = clean
    image = rec["radar/image"]
    assert image.static["Image:format"][0]["width"] == RADAR.shape[1]
    rgb = np.frombuffer(bytes(image.values("Image:buffer")[3]), dtype=np.uint8).reshape(*RADAR.shape, 3)
    np.testing.assert_array_equal(rgb, colormap_power(radar_frame(3, RADAR.shape)[None])[0])
    assert len({tuple(c) for c in rgb.reshape(-1, 3)}) > 10  # a ramp of power, not one flat colour


def test_every_radar_frame_pairs_on_a_clean_session(clean):
    _, rec = clean
    status = rec["pairing/status"].values("TextDocument:text")
    assert len(status) == 96 and not any("UNPAIRED" in s for s in status)
    assert status[2] == "radar frame 2 <-> lidar frame 4 (-14.7 ms)"  # 0.25 s vs 4/17 s
    assert "pairing/unpaired" not in rec
    assert np.nanmax(np.abs(rec["pairing/offset_ms"].values("Scalars:scalars"))) <= 1e3 / 17 / 2 + 1e-3


def test_windows_as_two_lanes_with_labels(clean):
    path, rec = clean
    lanes = {k: rec[f"windows/lane{k}"] for k in (0, 1)}
    assert "windows/lane2" not in rec
    np.testing.assert_allclose(lanes[0].times_s(), [0, 5, 6, 11])
    assert lanes[0].values("StateChange:state") == ["w0 tiles", "", "w2 tiles", ""]
    np.testing.assert_allclose(lanes[1].times_s(), [3, 8])
    assert lanes[1].values("StateChange:state") == ["w1 tiles", ""]
    current = rec["windows/current"]
    np.testing.assert_allclose(current.times_s(), [0, 3, 4, 5, 6, 7, 8, 11])  # bounds, and half way between middles
    at_3s = current.values("TextDocument:text")[1]  # from 3 s: windows 0 and 1 overlap, 0's middle is nearer
    assert "| **0** (here) | 0.000 .. 5.000 | **tiles** | ok |" in at_3s and "| **1** | 3.000 .. 8.000 |" in at_3s
    assert "| **1** (here) | 3.000 .. 8.000 |" in current.values("TextDocument:text")[2]  # from 4 s
    assert "| 2 | 6.000 | 11.000 | tiles | ok | - |" in rec["windows/table"].static["TextDocument:text"][0]


def test_lanes_never_hold_overlapping_windows(clean):
    path, _ = clean
    windows = open_review(path).windows
    for lane in assign_lanes(windows):
        assert all(a.end_s <= b.start_s for a, b in pairwise(lane))


def test_gap_unplug_drops_and_low_quality_are_visible(troubled):
    _, rec = troubled
    gaps = rec["gaps/lidar"]
    np.testing.assert_allclose(gaps.times_s(), [4.0, 5.5])
    assert gaps.values("StateChange:state") == ["lidar gap: unplugged", ""]
    events = rec["events/lidar"]
    assert events.values("TextLog:text") == ["unplug: USB device gone", "reconnect: back on /dev/ttyACM0"]
    assert events.values("TextLog:level") == ["WARN", "INFO"]
    np.testing.assert_allclose(events.times_s(), [4.0, 5.5])
    fps = dict(zip(np.round(rec["stats/lidar/fps"].times_s()), rec["stats/lidar/fps"].values("Scalars:scalars"), strict=True))
    assert fps[4.0] == 17 and fps[5.0] == 0  # the bin 4..5 s is empty
    drops = rec["stats/radar/device_drops"].values("Scalars:scalars")
    assert drops[9] == 0 and drops[10] == 2 and drops[-1] == 2
    lane0 = rec["windows/lane0"].values("StateChange:state")
    assert lane0[0] == "w0 tiles [LOW QUALITY]" and lane0[2] == "w2 tiles"
    assert rec["windows/lane1"].values("StateChange:state")[0] == "w1 tiles [LOW QUALITY]"
    summary = rec["session/summary"].static["TextDocument:text"][0]
    assert "| radar | 96 | 8 | 2 | 0 | 0 | 0 |" in summary and "2 low quality" in summary


def test_radar_frames_in_the_gap_are_unpaired(troubled):
    _, rec = troubled
    unpaired = rec["pairing/unpaired"]
    # radar frames at 4.0 .. 5.5 s (12 frames) find no lidar frame within 29 ms
    np.testing.assert_allclose(unpaired.times_s(), [4.0, 5.5])
    assert unpaired.values("StateChange:state") == ["radar unpaired", ""]
    status = rec["pairing/status"].values("TextDocument:text")
    assert sum("UNPAIRED" in s for s in status) == 12
    assert status[32].startswith("radar frame 32: UNPAIRED (nearest lidar frame")
    offsets = np.asarray(rec["pairing/offset_ms"].values("Scalars:scalars"))
    assert np.isnan(offsets[32:44]).all() and not np.isnan(offsets[:32]).any()


def test_label_change_shows_in_rereview_with_history(tmp_path):
    path = make_session(tmp_path)
    request = LabelRequest(label="wet_tiles", window=1, note="puddle")
    set_labels(SessionLabels(path), [request], annotator="ana")
    rec = read_rrd(write_review(open_review(path), tmp_path / "again.rrd"))
    assert rec["windows/lane1"].values("StateChange:state") == ["w1 wet_tiles", ""]
    assert rec["windows/lane0"].values("StateChange:state")[0] == "w0 tiles"
    table = rec["windows/table"].static["TextDocument:text"][0]
    assert "| 1 | 3.000 | 8.000 | wet_tiles | ok | tiles -> wet_tiles by ana at " in table and "(puddle)" in table
    colors = dict(
        zip(rec["windows/lane1"].static["StateConfiguration:values"], rec["windows/lane1"].static["StateConfiguration:colors"], strict=True)
    )
    lane0 = dict(
        zip(rec["windows/lane0"].static["StateConfiguration:values"], rec["windows/lane0"].static["StateConfiguration:colors"], strict=True)
    )
    assert colors["w1 wet_tiles"] != lane0["w0 tiles"]  # one colour per label


def test_default_blueprint_lays_out_sensors_windows_and_series(tmp_path):
    out = write_review(open_review(make_session(tmp_path)), tmp_path / "bp.rrd")
    views = blueprint_views(out)
    assert views["radar"][:2] == ("2D", "radar") and views["lidar"][:2] == ("2D", "lidar")
    assert views["window under cursor"][:2] == ("TextDocument", "windows/current")
    assert views["windows, gaps, unpaired"] == ("StateTimeline", "/", ["/windows/lane0", "/windows/lane1", "/gaps/**", "/pairing/unpaired"])
    assert views["frame rate (fps)"][2] == ["/stats/radar/fps", "/stats/lidar/fps"]
    assert views["events"][:2] == ("TextLog", "/events")
    assert blueprint_components(out)["time_panel"]["TimePanelBlueprint:timeline"] == ["session_time"]


def test_window_option_selects_its_span_in_the_blueprint(tmp_path):
    path = make_session(tmp_path)
    out = write_review(open_review(path), tmp_path / "w2.rrd", window=2)
    panel = blueprint_components(out)["time_panel"]
    assert panel["TimePanelBlueprint:time_selection"] == [{"min": 6_000_000_000, "max": 11_000_000_000}]
    assert panel["TimePanelBlueprint:timeline"] == ["session_time"]
    with pytest.raises(LabelError, match="window 9 does not exist; ids run 0..2"):
        write_review(open_review(path), tmp_path / "bad.rrd", window=9)


def test_viewer_check_names_the_missing_display():
    with pytest.raises(ViewerError, match="no display .* `--out review.rrd`"):
        check_viewer_can_start(env={"PATH": ""}, platform="linux")
    check_viewer_can_start(env={"DISPLAY": ":0", "PATH": ""}, platform="linux")  # finds the venv's viewer


def test_the_window_under_cursor_panel_names_the_window_label_here_picks(clean):
    """At any time, the window the panel marks is `window_at`'s (which `saeda label here`
    labels); they disagreed inside two overlapping windows (panel: the first)."""
    path, rec = clean
    windows = open_review(path).windows
    current = rec["windows/current"]
    times, texts = current.times_s(), current.values("TextDocument:text")
    for t in np.arange(0.0, 11.0, 0.05):
        text = texts[int(np.searchsorted(times, t + 1e-9, side="right")) - 1]
        chosen = window_at(windows, float(t))
        assert f"| **{chosen.id}** (here) |" in text and f"--window {chosen.id} " in text, t


@pytest.mark.train  # matplotlib comes with the trainer's extra
def test_the_radar_colormap_table_is_matplotlibs_inferno():
    import matplotlib

    from saeda_collect.review.colormap import LUT, NAME

    expected = (matplotlib.colormaps[NAME](np.arange(256))[:, :3] * 255).round().astype(np.uint8)
    np.testing.assert_array_equal(LUT, expected)
