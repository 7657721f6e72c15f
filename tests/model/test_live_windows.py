"""The live robot cuts the windows curation cuts (one windowing code for both)."""

import numpy as np
from model_datasets import make_session

from saeda_collect.session.reader import Session
from saeda_collect.windows import WindowParams, compute_windows
from saeda_model.live import WindowBuffer


def test_live_buffer_cuts_the_curation_windows(tmp_path):
    session = Session(make_session(tmp_path, "tiles", 20.0, seed=3))
    params = WindowParams(4.0, 2.5)
    curated = compute_windows(session, params)
    seconds, frames = session.seconds("radar"), np.asarray(session.frames("radar")[:])
    buffer, live = WindowBuffer(params, session.fps("radar")), []
    for data, t in zip(frames, seconds, strict=True):
        live += buffer.add(data, float(t))
    assert len(live) >= len(curated) - 1 >= 4
    for (start, window_frames, window_seconds), w in zip(live, curated, strict=True):
        span = w.spans["radar"]
        assert start == w.start_s
        assert np.array_equal(window_frames, frames[span.start : span.stop]) and np.array_equal(
            window_seconds, seconds[span.start : span.stop]
        )
