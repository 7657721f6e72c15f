"""Regenerate the README's pictures of the annotator's loop (SIMULATED route session).

    python tools/make_screenshots.py [--out docs]

Renders a 3-minute route session, opens it in a headless Rerun viewer (WGPU_BACKEND=vulkan,
Mesa's lavapipe) as `saeda annotate` does, with its suggestions, labels its first three
suggested segments the way an annotator does (n, then the class key), and saves
OUT/annotate.png (the viewer: frames, lanes, the suggested segments, the label pad's
panel) and OUT/annotate-web.png (the same pad as `--web` serves it, in headless Chromium).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from saeda_collect.annotate.start import start_annotation
from saeda_collect.demo_data import route_sessions
from saeda_collect.simulation.route import random_route, surface_at
from saeda_collect.suggestions.plugins import suggestions

TESTS = Path(__file__).resolve().parent.parent / "tests" / "helpers"


def label_segments(annotation, legs, count: int) -> None:
    """n to the next segment, then the class the route says is under the cursor."""
    for _ in range(count):
        outcome = annotation.press("n")
        if not outcome.ok:
            raise SystemExit(outcome.line)
        key = str(annotation.classes.index(surface_at(legs, annotation.viewer.cursor_s())) + 1)
        print(annotation.press(key).line)


def web_shot(annotation, path: Path) -> None:
    from headless_chromium import headless_chromium

    from saeda_collect.annotate.web import PadServer

    with PadServer(annotation) as server, headless_chromium("--window-size=1100,760") as driver:
        threading.Thread(target=server.serve_forever, daemon=True).start()
        try:
            driver.get(server.url)
            time.sleep(1.0)
            driver.save_screenshot(str(path))
        finally:
            server.shutdown()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("docs"))
    args = ap.parse_args()
    os.environ.setdefault("WGPU_BACKEND", "vulkan")
    os.environ.setdefault("RUST_LOG", "warn,re_grpc_client=off,re_sdk=off")
    sys.path.insert(0, str(TESTS))
    from headless_viewer import spawn_headless, wait_for_timeline

    folder = Path(tempfile.mkdtemp(prefix="screenshots-"))
    legs = random_route("floor", np.random.default_rng(3), seconds=180.0, changes=(4, 5))
    (session,) = route_sessions(folder, "floor", [legs], [2])
    viewer = spawn_headless()
    try:
        annotation, link = start_annotation(
            str(session),
            session_id=None,
            viewer_url=viewer.url,
            annotator="ana",
            suggest=lambda item: suggestions(item.session, item.windows),
        )
        wait_for_timeline(viewer, 170_000_000_000)
        label_segments(annotation, legs, 3)
        time.sleep(1.5)  # the viewer draws the re-logged lanes on its next frames
        args.out.mkdir(parents=True, exist_ok=True)
        viewer.save_screenshot(str((args.out / "annotate.png").resolve()))
        web_shot(annotation, args.out / "annotate-web.png")
        link.close()
    finally:
        viewer.quit()
        shutil.rmtree(folder, ignore_errors=True)
    print(f"wrote {args.out / 'annotate.png'} and {args.out / 'annotate-web.png'}")


if __name__ == "__main__":
    main()
