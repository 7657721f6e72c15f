"""A route: one simulated session over several surfaces in turn ("tiles:40,thin_carpet:60").

Leg k holds the floor for its seconds; at each change the boundary between two floors
sweeps through the sensors' field of view. Both sensors see it at the same moment: the
lidar's columns ahead of the boundary already show the next floor, and the radar's
return is the mix of the two floors in that proportion. A moving robot takes the lidar
view's width over its speed to cross it (2-3 s on the floor surfaces); a static rig
(sandpaper) sees the next sheet slid in over SHEET_SWAP_S. The view is half on each
floor at the change time itself.

The route is the simulator's truth, stored with its settings in the session (the oracle
of tests and benchmarks), never a label.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from saeda_collect.errors import ConfigError
from saeda_collect.simulation.render import LidarRenderer, RadarRenderer, make_renderer
from saeda_collect.simulation.surfaces import VIEW_COLS
from saeda_collect.tasks import get_task

SHEET_SWAP_S = 2.0  # a static rig: the next sandpaper sheet slides under the sensors this fast
MAX_LEGS = 100
MAX_ROUTE_S = 24 * 3600.0


@dataclass(frozen=True)
class Leg:
    surface: str
    seconds: float


def parse_route(text: str, task: str) -> tuple[Leg, ...]:
    """ "tiles:40,thin_carpet:60" -> the legs; ConfigError names the bad part."""
    legs = []
    for part in text.split(","):
        surface, sep, seconds = part.strip().partition(":")
        if not sep or not surface:
            raise ConfigError(f"--route {text!r}: {part.strip()!r} is not SURFACE:SECONDS (e.g. tiles:40,thin_carpet:60)")
        try:
            value = float(seconds)
        except ValueError:
            raise ConfigError(f"--route {text!r}: {seconds!r} in {part.strip()!r} is not a number of seconds") from None
        legs.append((surface, value))
    return route_from_legs(legs, task, f"--route {text!r}")


def route_from_legs(legs: Sequence[Sequence[object]], task: str, source: str) -> tuple[Leg, ...]:
    """Legs as stored ([[surface, seconds], ...]) checked against the task; ConfigError names `source`."""
    if not 1 <= len(legs) <= MAX_LEGS:
        raise ConfigError(f"{source}: a route has 1 to {MAX_LEGS} legs, not {len(legs)}")
    known = get_task(task)
    checked = []
    for leg in legs:
        if len(leg) != 2 or not isinstance(leg[0], str) or isinstance(leg[1], bool) or not isinstance(leg[1], (int, float)):
            raise ConfigError(f"{source}: leg {list(leg)!r} is not [surface, seconds]")
        surface, seconds = leg[0], float(leg[1])
        if surface not in known.labels:
            raise ConfigError(f"{source}: surface {surface!r} is not in task {task!r} ({', '.join(known.labels)})")
        if not 0 < seconds <= MAX_ROUTE_S:
            raise ConfigError(f"{source}: {surface}:{leg[1]} must last more than 0 and at most {MAX_ROUTE_S:g} seconds")
        checked.append(Leg(surface, seconds))
    if sum(leg.seconds for leg in checked) > MAX_ROUTE_S:
        raise ConfigError(f"{source}: the route lasts more than {MAX_ROUTE_S:g} s")
    return tuple(checked)


def random_route(
    task: str, rng: np.random.Generator, *, seconds: float = 180.0, changes: tuple[int, int] = (4, 6), min_leg_s: float = 15.0
) -> tuple[Leg, ...]:
    """A route of `seconds` with a number of changes drawn from `changes` (inclusive), each
    leg at least `min_leg_s` long and on another surface than the leg before it."""
    n = int(rng.integers(changes[0], changes[1] + 1)) + 1
    spare = seconds - n * min_leg_s
    if spare < 0:
        raise ConfigError(f"a route of {seconds:g} s cannot hold {n} legs of {min_leg_s:g} s")
    lengths = min_leg_s + spare * rng.dirichlet(np.ones(n))
    lengths = np.round(lengths, 1)
    lengths[-1] = round(seconds - lengths[:-1].sum(), 1)
    labels, surfaces = get_task(task).labels, []
    for _ in range(n):
        surfaces.append(str(rng.choice([s for s in labels if not surfaces or s != surfaces[-1]])))
    return tuple(Leg(s, float(x)) for s, x in zip(surfaces, lengths, strict=True))


def route_text(legs: Sequence[Leg]) -> str:
    return ",".join(f"{leg.surface}:{leg.seconds:g}" for leg in legs)


def route_seconds(legs: Sequence[Leg]) -> float:
    return float(sum(leg.seconds for leg in legs))


def change_times(legs: Sequence[Leg]) -> list[float]:
    """Seconds from session start at which the view is half on the next leg's floor."""
    return [float(t) for t in np.cumsum([leg.seconds for leg in legs])[:-1]]


def surface_at(legs: Sequence[Leg], t_s: float) -> str:
    """The floor under the middle of the view at `t_s` (the last leg's after the route)."""
    k = bisect.bisect_right(change_times(legs), t_s)
    return legs[min(k, len(legs) - 1)].surface


def window_truth(legs: Sequence[Leg], start_s: float, end_s: float) -> tuple[str, bool]:
    """The truth of a window [start_s, end_s): the surface under its middle, and whether a
    change falls inside it (it then shows two floors)."""
    straddles = any(start_s < c < end_s for c in change_times(legs))
    return surface_at(legs, (start_s + end_s) / 2), straddles


def crossing_s(renderer: LidarRenderer | RadarRenderer) -> float:
    """How long the boundary takes to cross the view of a leg rendered by `renderer`."""
    scene = renderer.scene
    if scene.surface.static or scene.speed_mm_s <= 0:
        return SHEET_SWAP_S
    return VIEW_COLS * scene.pitch_mm / scene.speed_mm_s


class RouteRenderer:
    """Frames of one sensor over a route, from one renderer per leg (see the module docstring)."""

    def __init__(self, legs: Sequence[Leg], renderers: Sequence[LidarRenderer | RadarRenderer]) -> None:
        self.legs, self.renderers = tuple(legs), list(renderers)
        self.changes = change_times(legs)
        self.crossings = [crossing_s(r) for r in self.renderers[:-1]]
        self.shape = self.renderers[0].shape
        self.columns = isinstance(self.renderers[0], LidarRenderer)  # lidar: a boundary in view; radar: a mix

    def frame(self, t: float) -> np.ndarray:
        k = bisect.bisect_right(self.changes, t)  # the leg whose time this is
        for change in (k - 1, k):  # the boundaries before and after may be in view
            if 0 <= change < len(self.changes):
                share = self._share_ahead(change, t)
                if 0.0 < share < 1.0:
                    return self._mix(change, t, share)
        return self.renderers[min(k, len(self.legs) - 1)].frame(t)

    def _share_ahead(self, change: int, t: float) -> float:
        """Share of the view already on leg change+1's floor at `t`."""
        return min(1.0, max(0.0, 0.5 + (t - self.changes[change]) / self.crossings[change]))

    def _mix(self, change: int, t: float, share: float) -> np.ndarray:
        behind, ahead = self.renderers[change].frame(t), self.renderers[change + 1].frame(t)
        if self.columns:  # the lidar's columns ahead of the boundary see the next floor
            cut = behind.shape[-1] - math.ceil(share * behind.shape[-1])
            out = behind.copy()
            out[..., cut:] = ahead[..., cut:]
            return out
        mixed = (1.0 - share) * behind.astype(np.float32) + share * ahead.astype(np.float32)  # radar: powers add
        return np.clip(np.rint(mixed), 0, 255).astype(behind.dtype)


def make_route_renderer(
    modality: str, legs: Sequence[Leg], task: str, shape: tuple[int, ...], seed: int, scene_seed: int | None, arena: dict | None = None
) -> RouteRenderer:
    """One sensor's renderer over `legs` (a surface met twice is one floor, rendered once)."""
    by_surface = {leg.surface: make_renderer(modality, leg.surface, task, shape, seed, scene_seed, arena) for leg in legs}
    return RouteRenderer(legs, [by_surface[leg.surface] for leg in legs])
