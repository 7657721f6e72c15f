"""The default layout: sensors side by side, the window/label panel, time series below.

    +-----------+-----------+------------------------+
    |  radar    |  lidar    | windows under cursor   |
    |  image    |  depth    | pairing / summary      |
    +-----------+-----------+------------------------+
    | window lanes, gaps, unpaired (state timeline)  |
    +----------------------+-------------------------+
    | fps / drops / offset | events (text log)       |
    +----------------------+-------------------------+

With a window id, the time panel selects that window's span and loops over it.
"""

from __future__ import annotations

import rerun.blueprint as rrb
from rerun.blueprint.components import AbsoluteTimeRange

from saeda_collect.review import paths
from saeda_collect.review.segments import assign_lanes
from saeda_collect.review.source import ReviewItem, window_span


def review_blueprint(item: ReviewItem, *, window: int | None = None, pad: bool = False, suggested: bool = False) -> rrb.Blueprint:
    """The review's layout; `pad` adds the label pad's panel (first tab) and the suggested segments' lane,
    `suggested` that lane alone."""
    sensors = sorted(item.session.sensors, key=item.session.fps)  # radar (8 fps) left of lidar (17 fps)
    top = rrb.Horizontal(
        *[rrb.Spatial2DView(origin=sensor, name=sensor) for sensor in sensors],
        rrb.Tabs(
            *([rrb.TextDocumentView(origin=paths.PAD, name="label pad")] if pad else []),
            rrb.Vertical(
                rrb.TextDocumentView(origin=paths.WINDOWS_CURRENT, name="window under cursor"),
                rrb.TextDocumentView(origin=paths.PAIR_STATUS, name="pairing"),
                row_shares=[3, 1],
            ),
            rrb.TextDocumentView(origin=paths.WINDOWS_TABLE, name="all windows"),
            rrb.TextDocumentView(origin=paths.SUMMARY, name="session"),
            name="windows",
        ),
        column_shares=[*([2] * len(sensors)), 2],
    )
    # Entity filters take "/**" only at the end, no mid-path wildcards: name every entity.
    n_lanes = len(assign_lanes(item.windows))
    lanes = rrb.StateTimelineView(
        origin="/",
        contents=[
            *([f"/{paths.SUGGESTED_SEGMENTS}"] if pad or suggested else []),
            *[f"/{paths.window_lane(k)}" for k in range(n_lanes)],
            "/gaps/**",
            f"/{paths.PAIR_UNPAIRED}",
        ],
        name="windows, gaps, unpaired",
    )
    series = rrb.Horizontal(
        rrb.TimeSeriesView(origin="/stats", contents=[f"/{paths.fps(s)}" for s in sensors], name="frame rate (fps)"),
        rrb.TimeSeriesView(origin="/stats", contents=[f"/{paths.device_drops(s)}" for s in sensors], name="device drops (cumulative)"),
        rrb.TimeSeriesView(origin="/pairing", contents=[f"/{paths.PAIR_OFFSET}"], name="pair offset (ms)"),
        rrb.TextLogView(origin="/events", name="events"),
    )
    return rrb.Blueprint(
        rrb.Vertical(top, lanes, series, row_shares=[5, 2, 2]),
        _time_panel(item, window),
        collapse_panels=False,
    )


def _time_panel(item: ReviewItem, window: int | None) -> rrb.TimePanel:
    if window is None:
        return rrb.TimePanel(timeline=paths.TIMELINE)
    start_s, end_s = window_span(item.windows, window)
    span = AbsoluteTimeRange(min=round(start_s * 1e9), max=round(end_s * 1e9))
    # Playing in a loop over the selection puts the cursor inside the window at once.
    return rrb.TimePanel(timeline=paths.TIMELINE, time_selection=span, loop_mode="selection", play_state="playing")
