"""Windows over real session folders: span, coverage, gaps and parameters."""

import pytest
from labelled_sessions import make_session

from saeda_collect.errors import ConfigError
from saeda_collect.session.reader import Session
from saeda_collect.windows import (
    WindowParams,
    compute_windows,
    training_windows,
    window_at,
    windows_frame,
)


def test_default_windows_are_5s_with_3s_stride_over_the_common_span(tmp_path):
    windows = compute_windows(Session(make_session(tmp_path, 20.0)))
    # Common span 0 .. 19.875 s (radar's last frame): starts 0, 3, ..., 12 (12 + 5 = 17; 15 + 5 > 19.875).
    assert [w.start_s for w in windows] == [0.0, 3.0, 6.0, 9.0, 12.0]
    assert [w.id for w in windows] == [0, 1, 2, 3, 4]
    assert all(w.end_s - w.start_s == pytest.approx(5.0) for w in windows)
    assert windows[1].spans["radar"].start == 24 and windows[1].spans["radar"].stop == 64
    assert windows[1].spans["lidar"].stop - windows[1].spans["lidar"].start == 85
    assert all(w.spans["radar"].coverage == 1.0 and not w.low_quality for w in windows)


def test_session_shorter_than_a_window_has_none(tmp_path):
    session = Session(make_session(tmp_path, 4.0))
    assert compute_windows(session) == []
    frame = windows_frame([])
    assert len(frame) == 0 and "window" in frame.columns


def test_length_and_stride_are_configurable(tmp_path):
    session = Session(make_session(tmp_path, 20.0))
    windows = compute_windows(session, WindowParams(length_s=2.0, stride_s=2.0))
    assert [w.start_s for w in windows] == [2.0 * i for i in range(9)]
    assert windows[0].spans["radar"].stop == 16  # 2 s of 8 fps, no overlap
    assert windows[1].spans["radar"].start == 16


def test_a_dropped_stretch_lowers_coverage_and_marks_low_quality(tmp_path):
    session = Session(make_session(tmp_path, 20.0, drop=("lidar", 7.0, 8.5)))
    windows = compute_windows(session)
    by_id = {w.id: w for w in windows}
    # 1.5 s of 5 s missing: coverage 0.7 in windows 1 (3-8 s, 1 s missing) and 2 (6-11 s).
    assert by_id[2].spans["lidar"].coverage == pytest.approx(0.7, abs=0.02)
    assert by_id[2].low_quality and "lidar coverage" in by_id[2].reasons[0]
    assert by_id[1].spans["lidar"].coverage == pytest.approx(0.8, abs=0.02) and by_id[1].low_quality
    assert by_id[2].spans["radar"].coverage == 1.0
    assert not by_id[0].low_quality and not by_id[4].low_quality
    assert [w.id for w in training_windows(windows)] == [0, 3, 4]
    assert len(training_windows(windows, include_low_quality=True)) == 5


def test_a_recorded_gap_marks_the_windows_it_overlaps(tmp_path):
    session = Session(make_session(tmp_path, 20.0, gaps=[("radar", 10.2, 10.4)]))
    windows = compute_windows(session)
    assert [w.id for w in windows if w.low_quality] == [2, 3]  # 6-11 s and 9-14 s
    assert windows[2].reasons == ("radar gap 10.20..10.40 s",)
    assert windows[2].spans["radar"].coverage == 1.0  # the gap alone, not coverage, marks it


def test_min_coverage_is_configurable(tmp_path):
    session = Session(make_session(tmp_path, 20.0, drop=("lidar", 7.0, 8.5)))
    lenient = compute_windows(session, WindowParams(min_coverage=0.6))
    assert not any(w.low_quality for w in lenient)


@pytest.mark.parametrize("kwargs", [{"length_s": 0}, {"stride_s": -1}, {"min_coverage": 1.5}])
def test_bad_parameters_are_refused(kwargs):
    with pytest.raises(ConfigError):
        WindowParams(**kwargs)


def test_params_round_trip_and_window_at(tmp_path):
    params = WindowParams(4.0, 2.0, 0.8)
    assert WindowParams.from_dict(params.to_dict()) == params
    windows = compute_windows(Session(make_session(tmp_path, 20.0)))
    assert window_at(windows, 3.9).id == 0  # in 0-5 and 3-8; 0-5 has the nearer middle (2.5 vs 5.5)
    assert window_at(windows, 4.1).id == 1
    assert window_at(windows, 18.0) is None
    assert windows[0].to_dict()["spans"]["radar"] == {"start": 0, "stop": 40, "coverage": 1.0}


def test_a_window_reads_back_what_to_dict_wrote():
    from saeda_collect.windows import SensorSpan, Window

    window = Window(3, 9.0, 14.0, {"lidar": SensorSpan(153, 238, 1.0), "radar": SensorSpan(72, 112, 0.85)}, True, ("radar coverage 0.85",))
    assert Window.from_dict(window.to_dict()) == window
