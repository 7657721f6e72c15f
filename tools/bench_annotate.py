"""Key press to re-logged lane: how long the label pad takes to answer, against a real viewer.

    python tools/bench_annotate.py [--minutes 10] [--presses 20]

A SIMULATED route session of MINUTES (rendered at simulated time), shown in a headless
Rerun viewer (WGPU_BACKEND=vulkan, Mesa's lavapipe); the annotation drives it as
`saeda annotate` does. Each press: the viewer's selection is moved (as a drag would, not
timed), then a class key is timed from the press to the lanes and the label panel logged
again and flushed to the viewer (the viewer asked for its selection, set_labels with its
lock and history, the lanes sent). Prints the median, the 90th percentile and the
slowest, and the same for the viewer's two questions alone (selection and cursor), side
by side.
"""

from __future__ import annotations

import argparse
import copy
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from saeda_collect.annotate.start import start_annotation
from saeda_collect.demo_data import route_sessions
from saeda_collect.simulation.route import random_route

TESTS = Path(__file__).resolve().parent.parent / "tests" / "helpers"


def select(viewer, start_s: float, end_s: float) -> None:
    blueprint = copy.deepcopy(viewer.get_blueprint(of="recording").blueprint)
    panel = blueprint.setdefault("/time_panel", {}).setdefault("TimePanelBlueprint", {})
    panel.update(timeline="session_time", time_selection={"min": round(start_s * 1e9), "max": round(end_s * 1e9)})
    viewer.set_blueprint(blueprint, of="recording")


def summary(times_ms: list[float]) -> str:
    ordered = sorted(times_ms)
    p90 = ordered[min(len(ordered) - 1, int(round(0.9 * (len(ordered) - 1))))]
    return f"median {statistics.median(ordered):6.1f} ms  p90 {p90:6.1f} ms  max {ordered[-1]:6.1f} ms"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--presses", type=int, default=20)
    args = ap.parse_args()
    os.environ.setdefault("WGPU_BACKEND", "vulkan")
    os.environ.setdefault("RUST_LOG", "warn,re_grpc_client=off,re_sdk=off")
    sys.path.insert(0, str(TESTS))
    from headless_viewer import spawn_headless, wait_for_timeline

    folder = Path(tempfile.mkdtemp(prefix="bench-annotate-"))
    rng = np.random.default_rng(0)
    seconds = args.minutes * 60
    legs = random_route("floor", rng, seconds=seconds, changes=(8, 12))
    t0 = time.perf_counter()
    (session,) = route_sessions(folder, "floor", [legs], [1])
    print(f"SIMULATED route session of {seconds:g} s ({len(legs)} legs), rendered in {time.perf_counter() - t0:.1f} s")
    viewer = spawn_headless()
    try:
        annotation, link = start_annotation(str(session), session_id=None, viewer_url=viewer.url, annotator="bench")
        wait_for_timeline(viewer, int((seconds - 10) * 1e9), timeout_s=120)
        windows = annotation.windows
        print(f"{len(windows)} windows; {args.presses} presses, each on a selection of 4 windows")
        keys, asks = [], []
        for i in range(args.presses):
            first = int(rng.integers(0, len(windows) - 4))
            select(viewer, windows[first].start_s, windows[first + 3].end_s)
            time.sleep(0.05)  # let the viewer take the new blueprint, as a drag's end would
            began = time.perf_counter()
            outcome = annotation.press(str(1 + i % 8))
            keys.append((time.perf_counter() - began) * 1e3)
            if not outcome.ok:
                raise SystemExit(f"press {i}: {outcome.line}")
            began = time.perf_counter()
            link.selection(), link.cursor_s()
            asks.append((time.perf_counter() - began) * 1e3)
        print(f"key press -> lanes re-logged and flushed  {summary(keys)}")
        print(f"viewer's selection + cursor alone         {summary(asks)}")
        link.close()
    finally:
        viewer.quit()
        shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
