"""The tasks of the paper and their label sets.

Classification tasks label windows with class names; the sandpaper task labels
them with grits, whose regression target is the ISO 6344 roughness.
"""

from __future__ import annotations

from dataclasses import dataclass

from saeda_collect.errors import LabelError

UNLABELLED = "unlabelled"  # how a missing label (None: a session captured --unlabelled) is shown; no task's class


def label_text(label: str | None) -> str:
    """A label as people read it: "unlabelled" for None."""
    return UNLABELLED if label is None else label


@dataclass(frozen=True)
class Task:
    name: str
    kind: str  # "classification" | "regression"
    labels: tuple[str, ...]
    # Regression target per label (micrometres for sandpaper); empty for classification.
    targets: dict[str, float]
    unit: str = ""  # of the regression targets (and so of a regression model's predictions)

    def check_label(self, label: str) -> str:
        if label not in self.labels:
            raise LabelError(f"label {label!r} is not in task {self.name!r}; expected one of: {', '.join(self.labels)}")
        return label

    def target(self, label: str) -> float:
        """Regression target of a label (roughness in micrometres for sandpaper)."""
        return self.targets[self.check_label(label)]


FLOOR = Task(
    name="floor",
    kind="classification",
    labels=(
        "wooden_floor",
        "tiles",
        "thin_carpet",
        "thick_carpet",
        "leather",
        "wet_wooden_floor",
        "wet_tiles",
        "wet_leather",
    ),
    targets={},
)

# ISO 6344 grit -> average particle roughness in micrometres (paper, Table II).
SANDPAPER_ROUGHNESS_UM = {"120": 59.5, "240": 30.0, "320": 23.1, "500": 15.1, "1000": 9.2}

SANDPAPER = Task(
    name="sandpaper",
    kind="regression",
    labels=tuple(SANDPAPER_ROUGHNESS_UM),
    targets=dict(SANDPAPER_ROUGHNESS_UM),
    unit="um",
)

ACTIVITY = Task(
    name="activity",
    kind="classification",
    labels=("bending", "check_watch", "call", "single_wave", "walking", "two_wave", "normal_standing"),
    targets={},
)

TASKS: dict[str, Task] = {t.name: t for t in (FLOOR, SANDPAPER, ACTIVITY)}


def get_task(name: str) -> Task:
    try:
        return TASKS[name]
    except KeyError as err:
        raise LabelError(f"unknown task {name!r}; expected one of: {', '.join(TASKS)}") from err
