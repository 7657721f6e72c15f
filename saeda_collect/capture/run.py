"""One capture from a rig: check the label, build the drivers, record with signals handled."""

from __future__ import annotations

import dataclasses
import secrets
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from saeda_collect.capture.recorder import CaptureResult, LiveStatus, Recorder, stop_on_signals
from saeda_collect.config import RigConfig, simulated_rig
from saeda_collect.devices.registry import make_sensor
from saeda_collect.errors import ConfigError
from saeda_collect.simulation.route import Leg
from saeda_collect.tasks import get_task

SEED_RANGE = 2**31  # drawn seeds lie in [0, SEED_RANGE)


def simulated_capture_rig(
    task: str, surface: str | None, *, seed: int | None = 0, realtime: bool = True, route: Sequence[Leg] | None = None
) -> RigConfig:
    """The embedded simulated rig, each sensor told what surface (or grit) it looks at, or
    the `route` of surfaces it crosses in turn (then `surface` is None).

    `seed` None draws a fresh one, so that two captures of one surface are two scenes.
    The seed used stays in the rig config the session stores (`config.simulation_settings`),
    and so does the route: the simulator's truth, never a label.
    """
    if (surface is None) == (route is None):
        raise ConfigError("the simulated rig renders one surface or one route, not both or neither")
    view: dict[str, Any] = {"route": [[leg.surface, leg.seconds] for leg in route]} if route else {"surface": surface}
    if surface is not None:
        get_task(task).check_label(surface)
    rig = simulated_rig(secrets.randbelow(SEED_RANGE) if seed is None else seed)
    sensors = {
        name: dataclasses.replace(s, options={**s.options, **view, "task": task, "realtime": realtime}) for name, s in rig.sensors.items()
    }
    return dataclasses.replace(rig, sensors=sensors)


def check_request(task: str, label: str | None, duration_s: float) -> None:
    """Refuse an unknown task, a label not in it, and a duration that is not > 0."""
    known_task = get_task(task)  # an unknown task is refused, labelled or not
    if label is not None:
        known_task.check_label(label)
    if duration_s <= 0:
        raise ConfigError(f"--duration {duration_s}: must be > 0 seconds")


def record(
    rig: RigConfig,
    out_dir: str | Path,
    *,
    task: str,
    label: str | None,
    duration_s: float,
    operator: str | None = None,
    note: str = "",
    on_update: Callable[[LiveStatus], None] | None = None,
) -> CaptureResult:
    """Record `duration_s` seconds of every sensor of `rig` into one new session under `out_dir`.

    SIGINT and SIGTERM finish the session early (status "complete"). `label` None
    records a session without a label (its windows are labelled later, or used as pairs).
    """
    check_request(task, label, duration_s)
    sensors = {name: make_sensor(config) for name, config in rig.sensors.items()}
    recorder = Recorder(
        sensors, out_dir, rig=rig, task=task, label=label, duration_s=duration_s, operator=operator, note=note, on_update=on_update
    )
    with stop_on_signals(recorder):
        return recorder.run()
