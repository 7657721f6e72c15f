"""What suggestions save an annotator, and how well their change points meet a route (SIMULATED).

    python tools/bench_annotation.py [--sessions 8] [--scenes 3]     # effort + change points
    python tools/bench_annotation.py --calibrate                     # the penalty sweep the detector's constants come from

Sessions: `--sessions` random floor routes of 180 s with 4-6 changes (random_route, seed
ROUTE_SEED), captured at simulated time in `--scenes` scene seeds (route_sessions). The
route is the oracle, never a label.

Effort (the first scene): an ideal scripted annotator drives the `Annotation` API through
a ScriptedViewer. It presses n (the cursor and the selection move to the next window
needing a label and its suggested segment) and the class key the route gives; where the
selection would label a window wrongly (it holds a change, or another surface) it first
drags the selection to the part of the segment on one surface (a drag, counted apart);
a window it cannot label rightly (across a true change) it leaves. Once nothing is left,
it walks the check order with n and relabels a wrongly labelled window there (the window
checked and those overlapping it) under the cursor. Without suggestions n selects one
window at a time: labelling window by window, the baseline. Actions: class keys, s, u;
navigation (n, p) and drags are counted apart. Agreement: a window whose truth is one
surface carries it; one across a true change ends unlabelled between two labels (mixed).
Targets: agreement >= 98% in <= legs + 2 actions per session.

Change points (every scene): a suggested change point matches a true one within one
window stride (3 s), one to one. Targets: recall >= 0.9, precision >= 0.8.

Calibration (--calibrate): other routes (CALIBRATION_SEED, scene seeds 100-102) and 8
one-surface sessions of 90 s (every change found there is spurious), each penalty and
number of passes side by side.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from saeda_collect.annotate.annotation import Annotation
from saeda_collect.annotate.attention import unlabelled
from saeda_collect.annotate.scripted import ScriptedViewer
from saeda_collect.annotate.viewer_link import TimeRange
from saeda_collect.demo_data import route_sessions
from saeda_collect.labels import SessionLabels
from saeda_collect.session.reader import Session
from saeda_collect.simulation.route import Leg, change_times, random_route, route_text, window_truth
from saeda_collect.suggestions import Suggestions, suggest
from saeda_collect.suggestions.changes import ChangeSearch, change_points
from saeda_collect.suggestions.features import session_features
from saeda_collect.tasks import FLOOR
from saeda_collect.windows import DEFAULT_STRIDE_S, compute_windows, window_at

TASK = "floor"
ROUTE_SEED, CALIBRATION_SEED = 18, 7
PENALTIES = (0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0)


@dataclass
class Effort:
    actions: int = 0  # class keys, s, u
    navigation: int = 0  # n, p
    drags: int = 0  # selections dragged, cleared or clicked by the annotator
    agreement: float = 0.0
    wall_s: float = 0.0


def build(folder: Path, routes: list[tuple[Leg, ...]], scenes: list[int]) -> list[tuple[Path, tuple[Leg, ...], int]]:
    out = []
    for scene in scenes:
        (folder / f"scene{scene}").mkdir(parents=True)
        paths = route_sessions(folder / f"scene{scene}", TASK, routes, [scene] * len(routes))
        out += [(p, legs, scene) for p, legs in zip(paths, routes, strict=True)]
    return out


def matched(found: list[float] | tuple[float, ...], true: list[float], tolerance: float = DEFAULT_STRIDE_S) -> list[float]:
    """Distances of the one-to-one matches within `tolerance`, nearest pairs first."""
    pairs = sorted((abs(f - t), i, j) for i, f in enumerate(found) for j, t in enumerate(true) if abs(f - t) <= tolerance)
    used_f, used_t, distances = set(), set(), []
    for d, i, j in pairs:
        if i not in used_f and j not in used_t:
            used_f.add(i), used_t.add(j), distances.append(d)
    return distances


# --- the scripted annotator ------------------------------------------------------------


class Oracle:
    """An ideal annotator of one session copy, the route its truth; a `trusting` one never
    drags nor walks the checks: it presses the surface of the most of the selection."""

    def __init__(self, path: Path, legs: tuple[Leg, ...], suggestions: Suggestions | None, *, trusting: bool = False) -> None:
        self.viewer, self.legs, self.effort, self.trusting = ScriptedViewer(), legs, Effort(), trusting
        self.pad = Annotation(lambda: SessionLabels(path), Session(path).session_id, self.viewer, "oracle", suggestions)
        self.keys = {name: str(i + 1) for i, name in enumerate(self.pad.classes)}
        self.truth = [window_truth(legs, w.start_s, w.end_s) for w in self.pad.windows]
        bounds = [0.0, *change_times(legs), float("inf")]
        self.leg_spans = [(a, b, leg.surface) for a, b, leg in zip(bounds[:-1], bounds[1:], legs, strict=True)]

    def run(self) -> Effort:
        began = time.perf_counter()
        self._label_everything()
        if not self.trusting:
            self._walk_the_checks()
        self.effort.wall_s = time.perf_counter() - began
        self.effort.agreement = self.agreement()
        return self.effort

    def _press(self, key: str) -> None:
        outcome = self.pad.press(key)
        if not outcome.ok:
            raise RuntimeError(f"the pad refused {key!r}: {outcome.line}")
        if key in ("n", "p"):
            self.effort.navigation += 1
        else:
            self.effort.actions += 1

    def _label_everything(self) -> None:
        left_across: set[int] = set()  # windows across a true change: they end mixed
        for _ in range(4 * len(self.pad.windows)):
            if set(unlabelled(self.pad.labels(), self.pad.mixed())) <= left_across:
                return
            self._press("n")
            window = window_at(self.pad.windows, self.viewer.cursor)
            surface, across = self.truth[window.id]
            chosen = self._selection_to_label()
            if chosen is not None:
                self._label(*chosen)
            elif across:
                left_across.add(window.id)
            else:
                self._label(None, surface)

    def _selection_to_label(self) -> tuple[TimeRange, str] | None:
        """The selection to press a key on (the suggested one, or the part of it on one
        surface) and that surface; None where no unlabelled window lies wholly on one."""
        span, labels = self.viewer.span, self.pad.labels()
        best = None
        for a, b, surface in self.leg_spans:
            piece = TimeRange(max(span.start_s, a), min(span.end_s, b))
            gain = sum(1 for i in self._inside(piece) if labels[i] is None)
            if gain and (best is None or gain > best[0]):
                best = (gain, piece, surface)
        if best is None:
            return None
        _, piece, surface = best
        wrong = not self.trusting and any(self.truth[i] != (surface, False) for i in self._inside(span))
        return (piece if wrong else span), surface

    def _label(self, span: TimeRange | None, surface: str) -> None:
        if span != self.viewer.span:
            self.viewer.span = span
            self.effort.drags += 1
        self._press(self.keys[surface])

    def _walk_the_checks(self) -> None:
        checks = self.pad.suggestions.check_order if self.pad.suggestions else ()
        for _ in checks:
            self._press("n")  # nothing is left unlabelled: n follows the check order
            here = window_at(self.pad.windows, self.viewer.cursor)
            seen = [i for i, w in enumerate(self.pad.windows) if w.start_s < here.end_s and here.start_s < w.end_s]
            for i in seen:
                surface, across = self.truth[i]
                if not across and self.pad.labels()[i] != surface:
                    w = self.pad.windows[i]
                    self.viewer.span, self.viewer.cursor = None, (w.start_s + w.end_s) / 2
                    self.effort.drags += 1
                    self._press(self.keys[surface])
            self.viewer.cursor = (here.start_s + here.end_s) / 2  # back to the check, where n goes on from

    def _inside(self, span: TimeRange) -> list[int]:
        return [i for i, w in enumerate(self.pad.windows) if w.start_s >= span.start_s and w.end_s <= span.end_s]

    def agreement(self) -> float:
        labels, mixed = self.pad.labels(), self.pad.mixed()
        right = [(labels[i] is None and i in mixed) if across else labels[i] == surface for i, (surface, across) in enumerate(self.truth)]
        return float(np.mean(right)) if right else 1.0


# --- the benchmarks ----------------------------------------------------------------------


def effort(sessions: list[tuple[Path, tuple[Leg, ...], int]], work: Path) -> None:
    print("\nEFFORT (SIMULATED route sessions; an ideal annotator, the route as its oracle)")
    print(
        f"{'session':<7} {'legs':>4} {'segs':>4} | {'with suggestions: actions':<25} {'nav':>4} {'drags':>5} {'agree':>6} {'wall s':>6} "
        f"| {'trusting: actions':<17} {'agree':>6} | {'window by window: actions':<25} {'nav':>4} {'agree':>6} {'wall s':>6}"
    )
    rows = []
    for k, (path, legs, _) in enumerate(sessions):
        session = Session(path)
        began = time.perf_counter()
        found = suggest(session, compute_windows(session))
        suggest_s = time.perf_counter() - began
        with_s = Oracle(_copy(path, work / f"s{k}"), legs, found).run()
        trusting = Oracle(_copy(path, work / f"t{k}"), legs, found, trusting=True).run()
        without = Oracle(_copy(path, work / f"b{k}"), legs, None).run()
        rows.append((len(legs), len(found.segments), with_s, without, suggest_s, trusting))
        ok = "(<= legs + 2)" if with_s.actions <= len(legs) + 2 else "(OVER legs + 2)"
        print(
            f"{k:<7} {len(legs):>4} {len(found.segments):>4} | {with_s.actions:>4} {ok:<20} {with_s.navigation:>4} {with_s.drags:>5} {with_s.agreement:>6.1%} "
            f"{with_s.wall_s:>6.2f} | {trusting.actions:>4} {'':<12} {trusting.agreement:>6.1%} "
            f"| {without.actions:>4} {'':<20} {without.navigation:>4} {without.agreement:>6.1%} {without.wall_s:>6.2f}"
        )
    legs_n = np.array([r[0] for r in rows])
    with_a, base_a = np.array([r[2].actions for r in rows]), np.array([r[3].actions for r in rows])
    agree = np.array([r[2].agreement for r in rows])
    print(
        f"mean actions per session: {with_a.mean():.2f} with suggestions (legs {np.mean(with_a - legs_n):+.2f}; within legs + 2 in "
        f"{int(np.sum(with_a <= legs_n + 2))} of {len(rows)}) vs {base_a.mean():.1f} window by window ({with_a.mean() / base_a.mean():.3f}x)"
    )
    print(
        f"agreement: mean {agree.mean():.2%}, lowest {agree.min():.2%} (window by window: lowest {min(r[3].agreement for r in rows):.2%}); "
        f"navigation {np.mean([r[2].navigation for r in rows]):.1f} vs {np.mean([r[3].navigation for r in rows]):.1f}, "
        f"drags {np.mean([r[2].drags for r in rows]):.2f} per session; trusting the suggestions (no drag, no check): "
        f"{np.mean([r[5].actions for r in rows]):.2f} actions, agreement mean {np.mean([r[5].agreement for r in rows]):.2%}, lowest {min(r[5].agreement for r in rows):.2%}"
    )
    print(
        f"wall time per session: {np.mean([r[2].wall_s for r in rows]):.2f} s with suggestions (+ {np.mean([r[4] for r in rows]):.2f} s to compute them) "
        f"vs {np.mean([r[3].wall_s for r in rows]):.2f} s window by window"
    )


def _copy(path: Path, where: Path) -> Path:
    return Path(shutil.copytree(path, where / path.name))


def change_point_bench(sessions: list[tuple[Path, tuple[Leg, ...], int]]) -> None:
    print(f"\nCHANGE POINTS (SIMULATED: {len(sessions)} sessions, matched within {DEFAULT_STRIDE_S:g} s, one to one)")
    found_n = true_n = 0
    distances: list[float] = []
    seconds = duration = 0.0
    for path, legs, _ in sessions:
        session = Session(path)
        began = time.perf_counter()
        found = change_points(session_features(session))
        seconds += time.perf_counter() - began
        duration += sum(leg.seconds for leg in legs)
        distances += matched(found, change_times(legs))
        found_n, true_n = found_n + len(found), true_n + len(legs) - 1
    print(
        f"recall {len(distances) / true_n:.3f} (target >= 0.9), precision {len(distances) / max(found_n, 1):.3f} (target >= 0.8): "
        f"{len(distances)} of {true_n} true changes found, {found_n} suggested"
    )
    print(
        f"location error of the matches: mean {np.mean(distances):.2f} s, largest {np.max(distances):.2f} s; "
        f"features + search {seconds / len(sessions):.2f} s per session ({seconds / duration:.2%} of its duration)"
    )


def calibrate(work: Path, scenes: list[int]) -> None:
    rng = np.random.default_rng(CALIBRATION_SEED)
    routes = [random_route(TASK, rng) for _ in range(8)]
    sessions = build(work / "routes", routes, scenes)
    single = route_sessions(_made(work / "one-surface"), TASK, [(Leg(s, 90.0),) for s in FLOOR.labels], list(range(len(FLOOR.labels))))
    series = [(session_features(Session(p)), change_times(legs)) for p, legs, _ in sessions]
    alone = [session_features(Session(p)) for p in single]
    print(f"CALIBRATION (SIMULATED: {len(sessions)} route sessions, scenes {scenes}, {len(alone)} one-surface sessions of 90 s)")
    print(f"{'penalty':>8} {'passes':>6} {'recall':>7} {'precision':>9} {'F1':>6} {'mean err s':>10} {'spurious in one-surface':>24}")
    for passes in (1, ChangeSearch().passes):
        for penalty in PENALTIES:
            search = ChangeSearch(penalty=penalty, passes=passes)
            found = [change_points(s, search) for s, _ in series]
            hits = [matched(f, t) for f, (_, t) in zip(found, series, strict=True)]
            tp, n_found, n_true = sum(map(len, hits)), sum(map(len, found)), sum(len(t) for _, t in series)
            recall, precision = tp / n_true, tp / max(n_found, 1)
            spurious = sum(len(change_points(s, search)) for s in alone)
            f1 = 2 * recall * precision / max(recall + precision, 1e-9)
            print(
                f"{penalty:>8g} {passes:>6} {recall:>7.3f} {precision:>9.3f} {f1:>6.3f} {np.mean([d for h in hits for d in h]):>10.2f} {spurious:>24}"
            )


def _made(folder: Path) -> Path:
    folder.mkdir(parents=True)
    return folder


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sessions", type=int, default=8, help="routes (default 8)")
    parser.add_argument("--scenes", type=int, default=3, help="scene seeds per route for the change points (default 3)")
    parser.add_argument("--calibrate", action="store_true", help="sweep the penalty on the calibration routes instead")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        if args.calibrate:
            calibrate(work, [100, 101, 102])
            return
        rng = np.random.default_rng(ROUTE_SEED)
        routes = [random_route(TASK, rng) for _ in range(args.sessions)]
        began = time.perf_counter()
        sessions = build(work / "sessions", routes, list(range(args.scenes)))
        print(
            f"{len(sessions)} SIMULATED route sessions of 180 s captured at simulated time in {time.perf_counter() - began:.1f} s; routes:"
        )
        for k, legs in enumerate(routes):
            print(f"  {k}: {route_text(legs)}")
        effort([s for s in sessions if s[2] == 0], work / "labelled")
        change_point_bench(sessions)


if __name__ == "__main__":
    main()
