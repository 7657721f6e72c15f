"""One training run: a dataset version in, a run folder out.

    result = train_run(RunSpec("floor-ds@1.0.0", source="lidar", target="radar", method="saeda",
                               labelled_per_class=5), out="runs/saeda-5")

The labelled target windows are drawn (seeded) per class from the train split; the
rest of the train split's target windows are the unlabelled pool; the source uses
every train-split label; scores are on the test split. The run folder holds:

    config.json             dataset version, package version, seed, method, settings, data view
    metrics.json            accuracy, macro F1, per-class scores, confusion matrix (or R^2, MSE, MAE)
    predictions.csv         one row per test window: session, window, truth, prediction
    confusion_matrix.png    (classification) or predictions.png (regression)
    tsne.png                target test features before and after adaptation
    model.pt                checkpoint, loads with torch.load(..., weights_only=True)
"""

from __future__ import annotations

import inspect
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from importlib import import_module
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from saeda_collect import __version__
from saeda_collect.dataset.reader import DatasetVersion, open_version
from saeda_collect.errors import ConfigError, DatasetError
from saeda_model.data import ViewSpec, WindowDataset, sensor_norms

CONFIG, METRICS, PREDICTIONS, CHECKPOINT = "config.json", "metrics.json", "predictions.csv", "model.pt"
RUN_FORMAT = "saeda-run/1"
EPOCH_CAPS = ("max_epochs", "head_max_epochs")  # constructor arguments that --epochs caps

# CLI name -> "module:Class"; imported only when used, so a method still landing
# does not break the others.
METHODS: dict[str, str] = {
    "saeda": "saeda_model.methods.saeda:SAEDA",
    "target-only": "saeda_model.methods.target_only:TargetOnly",
    "source-only": "saeda_model.methods.source_only:SourceOnly",
    "coral": "saeda_model.baselines:CORAL",
    "dann": "saeda_model.baselines:DANN",
    "vada": "saeda_model.baselines:VADA",
    "ape": "saeda_model.baselines:APE",
    "fusion": "saeda_model.methods.fusion:Fusion",
}


def method_class(name: str) -> type:
    """The class behind a CLI method name, e.g. 'saeda' -> SAEDA."""
    try:
        module, cls = METHODS[name].split(":")
    except KeyError:
        raise ConfigError(f"--method {name!r}: use one of {', '.join(METHODS)}") from None
    try:
        return getattr(import_module(module), cls)
    except (ImportError, AttributeError) as e:
        raise ConfigError(f"--method {name!r}: {module}.{cls} is not available in this install ({e})") from None


@dataclass(frozen=True)
class RunSpec:
    """Everything that decides a run (written to config.json)."""

    dataset: str
    source: str = "lidar"
    target: str = "radar"
    method: str = "saeda"
    labelled_per_class: int | None = 5  # None: every train-split target label
    seed: int = 0
    epochs: int | None = None  # cap on epochs per stage (None: the method's default)
    view: ViewSpec = ViewSpec()
    params: dict[str, Any] = field(default_factory=dict)  # extra method settings

    def __post_init__(self) -> None:
        if self.labelled_per_class is not None and self.labelled_per_class < 1:
            raise ConfigError(f"--labelled-per-class {self.labelled_per_class}: must be >= 1")
        if self.source == self.target and self.method not in ("target-only",):
            raise ConfigError(f"--source and --target are both {self.source!r}: name two different sensors")

    def method_settings(self, cls: type, task_kind: str) -> dict[str, Any]:
        """Constructor arguments of `cls`; `epochs` caps every stage the class knows of."""
        settings = {"task": task_kind, "seed": self.seed} | self.params
        if self.epochs:
            accepted = inspect.signature(cls.__init__).parameters
            settings |= {k: self.epochs for k in EPOCH_CAPS if k in accepted or k == "max_epochs"}
        return settings

    def to_dict(self) -> dict[str, Any]:
        return asdict(self) | {"view": self.view.to_dict()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RunSpec:
        return cls(**(d | {"view": ViewSpec.from_dict(d["view"])}))


@dataclass
class RunData:
    """The arrays of one run: source (all train labels), target labelled / pool / test."""

    xs: np.ndarray
    ys: np.ndarray
    xt: np.ndarray
    yt: np.ndarray
    xu: np.ndarray | None
    x_test: np.ndarray
    y_test: np.ndarray
    test_table: pd.DataFrame
    labelled_rows: list[int]


def draw_labelled(labels: np.ndarray, per_class: int | None, seed: int) -> list[int]:
    """Row indices of up to `per_class` windows per class (or per regression value), seeded."""
    rng = np.random.default_rng(seed)
    rows: list[int] = []
    for level in sorted(set(labels.tolist()), key=str):
        members = np.flatnonzero(labels == level)
        k = len(members) if per_class is None else min(per_class, len(members))
        rows.extend(rng.choice(members, size=k, replace=False).tolist())
    return sorted(rows)


def decode_splits(
    version: DatasetVersion, sensors: list[str], view: ViewSpec, on_window: Callable[[str, int, int], None] | None = None
) -> tuple[WindowDataset, WindowDataset]:
    """The train and test splits of `sensors`, every window decoded (cached)."""
    splits = []
    for name in ("train", "test"):
        ds = WindowDataset(version, sensors, split=name, spec=view)
        if len(ds) == 0:
            raise DatasetError(f"{version.source}: the {name} split has no windows; add sessions or check the splits (saeda dataset info)")
        ds.preload(None if on_window is None else lambda i, n=name, d=ds: on_window(n, i + 1, len(d)))
        splits.append(ds)
    return splits[0], splits[1]


def run_arrays(train: WindowDataset, test: WindowDataset, spec: RunSpec) -> RunData:
    """Arrays of one run from decoded splits: the seeded labelled draw, the pool, the test set."""
    y = train.labels()
    labelled = draw_labelled(y, spec.labelled_per_class, spec.seed)
    chosen = set(labelled)
    pool = [i for i in range(len(train)) if i not in chosen]
    return RunData(
        train.arrays(spec.source), y, train.arrays(spec.target, labelled), y[labelled],
        train.arrays(spec.target, pool) if pool else None, test.arrays(spec.target), test.labels(), test.table, labelled,
    )  # fmt: skip


def load_run_data(version: DatasetVersion, spec: RunSpec, on_window: Callable[[str, int, int], None] | None = None) -> RunData:
    """Decode the train and test splits and draw the labelled target windows."""
    train, test = decode_splits(version, sorted({spec.source, spec.target}), spec.view, on_window)
    return run_arrays(train, test, spec)


def write_json(path: Path, doc: dict[str, Any]) -> None:
    path.write_text(json.dumps(doc, indent=2, default=_jsonable) + "\n")


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON-able")


def read_config(run_dir: str | Path) -> dict[str, Any]:
    path = Path(run_dir) / CONFIG
    if not path.is_file():
        raise ConfigError(f"{run_dir}: not a run folder (no {CONFIG}); train one with `saeda train ... --out {run_dir}`")
    doc = json.loads(path.read_text())
    if doc.get("format") != RUN_FORMAT:
        raise ConfigError(f"{path}: format {doc.get('format')!r}, expected {RUN_FORMAT!r}")
    return doc


def run_config(version: DatasetVersion, spec: RunSpec, model: Any, data: RunData, norms: dict[str, Any]) -> dict[str, Any]:
    return {
        "format": RUN_FORMAT,
        "saeda_version": __version__,
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "spec": spec.to_dict(),
        "dataset": {"target": version.source, "version": version.version, "task": version.task.name,
                    "kind": version.task.kind, "window_params": version.attrs.get("window_params")},
        "method_class": type(model).__name__,
        "hyper_parameters": dict(model.config),
        "norms": {s: n.to_dict() for s, n in norms.items()},
        "counts": {"source": len(data.ys), "target_labelled": len(data.yt),
                   "target_unlabelled": 0 if data.xu is None else len(data.xu), "test": len(data.y_test)},
        "labelled_windows": [int(i) for i in data.labelled_rows],
    }  # fmt: skip


@dataclass
class RunResult:
    out: Path
    metrics: dict[str, Any]
    seconds: float
    files: list[str]


def fit_method(spec: RunSpec, kind: str, data: RunData, progress: Any = None) -> Any:
    """Build the method of `spec` and fit it on the run's arrays."""
    cls = method_class(spec.method)
    model = cls(**spec.method_settings(cls, kind), progress=progress)
    return model.fit(data.xs, data.ys, data.xt, data.yt, data.xu)


def train_run(
    spec: RunSpec,
    out: str | Path,
    *,
    progress: Any = None,
    on_window: Callable[[str, int, int], None] | None = None,
    pictures: bool = True,
) -> RunResult:
    """Train `spec` and write its run folder under `out` (created; must not hold a run)."""
    from saeda_model.evaluate import score, write_predictions

    if spec.method == "fusion":  # fit(X_a, y, X_b): there is no source/target split to fit on
        raise ConfigError("--method fusion needs both sensors at inference: it is the 'radar + lidar' column of `saeda sweep`")
    out = Path(out)
    if (out / CONFIG).exists():
        raise ConfigError(f"--out {out}: already holds a run; pick a new folder")
    started = time.perf_counter()
    version = open_version(spec.dataset)
    data = load_run_data(version, spec, on_window)
    model = fit_method(spec, version.task.kind, data, progress)
    y_pred = model.predict(data.x_test)
    metrics = score(version.task.kind, data.y_test, y_pred) | {"fit_seconds": round(time.perf_counter() - started, 2)}
    out.mkdir(parents=True, exist_ok=True)
    norms = sensor_norms(version, sorted({spec.source, spec.target}))
    write_json(out / CONFIG, run_config(version, spec, model, data, norms))
    write_json(out / METRICS, metrics)
    write_predictions(out / PREDICTIONS, data.test_table, data.y_test, y_pred)
    model.save(out / CHECKPOINT)
    if pictures:
        from saeda_model.pictures import run_pictures

        run_pictures(out, version.task.kind, model, data, metrics)
    files = sorted(p.name for p in out.iterdir())
    return RunResult(out, metrics, time.perf_counter() - started, files)
