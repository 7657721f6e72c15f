"""One training run: a dataset version in, a run folder out.

    result = train_run(RunSpec(dataset="floor-ds@1.0.0", source="lidar", target="radar", method="saeda",
                               labelled_per_class=5), out="runs/saeda-5")

Where labels and pairs come from is the spec's protocol (see RunSpec): under "paper"
the labelled target windows are drawn (seeded) per class from the train split, every
train-split window is a pair (target view unlabelled, source view beside it) and the
source uses every train-split label; under "rig" the unlabelled sessions give the
pairs. With every label, the val split's held-out sessions decide when TargetOnly
stops. Scores are on the test split. The run folder holds:

    config.json             dataset version, package version, seed, method, settings, window transform, train sessions
    metrics.json            accuracy, macro F1, per-class scores, confusion matrix (or R^2, MSE, MAE), warnings
    predictions.csv         one row per test window: session, window, truth, prediction
    confusion_matrix.png    (classification) or predictions.png (regression)
    tsne.png                target test features before and after adaptation
    model.pt                checkpoint, loads with torch.load(..., weights_only=True)
"""

from __future__ import annotations

import contextlib
import json
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from saeda_collect import __version__
from saeda_collect.dataset.reader import DatasetVersion
from saeda_collect.errors import ConfigError, DatasetError, DiskError
from saeda_collect.outputs import whole_folder, write_file
from saeda_model import distributed
from saeda_model.data import WindowDataset
from saeda_model.diagnostics import collapse_warnings, shared_scene_notes, source_only_note
from saeda_model.methods.checks import ModelError
from saeda_model.preflight import check_pairs, open_release, rig_needs_pairs
from saeda_model.run_config import CONFIG, LabelBudget, RunConfig, RunSpec, TrainedOn, method_class
from saeda_model.transform import WindowTransform

METRICS, PREDICTIONS, CHECKPOINT = "metrics.json", "predictions.csv", "model.pt"


def new_method(spec: RunSpec, problem: str, progress: Any = None) -> Any:
    """The unfitted method of `spec`: bad settings fail here, before any window is decoded."""
    cls = method_class(spec.method)
    try:
        return cls(**spec.method_settings(cls, problem), progress=progress)
    except ModelError as e:  # the settings name the one refused
        raise ConfigError(f"--param for {spec.method}: {e}") from e


@dataclass(kw_only=True)
class RunData:
    """The arrays of one run: source, labelled target, pairs (target + source views), test."""

    xs: np.ndarray
    ys: np.ndarray
    xt: np.ndarray
    yt: np.ndarray
    xu: np.ndarray | None  # target view of the pairs (unlabelled for the method)
    xsp: np.ndarray | None  # source view of the same moments
    x_test: np.ndarray
    y_test: np.ndarray
    test_table: pd.DataFrame
    labelled_rows: list[int]
    budget: LabelBudget
    train_sessions: list[str]
    validation: tuple[np.ndarray, np.ndarray] | None = None  # target windows + labels of the val split


def draw_labelled(labels: np.ndarray, per_class: int | None, seed: int) -> list[int]:
    """Row indices of up to `per_class` windows per class (or per regression value), seeded."""
    rng = np.random.default_rng(seed)
    rows: list[int] = []
    for level in sorted(set(labels.tolist()), key=str):
        members = np.flatnonzero(labels == level)
        k = len(members) if per_class is None else min(per_class, len(members))
        rows.extend(rng.choice(members, size=k, replace=False).tolist())
    return sorted(rows)


def hidden_session_rows(train: WindowDataset, rows: np.ndarray, per_class: int, seed: int) -> np.ndarray:
    """Rows (of `rows`, labelled) of `per_class` seeded train sessions per class whose labels the rig protocol hides."""
    if per_class == 0:
        return np.zeros(0, int)
    table, rng = train.table.iloc[rows], np.random.default_rng([seed, 7])
    hidden: list[str] = []
    for label, group in sorted(table.groupby("label")["session_id"], key=lambda kv: str(kv[0])):
        sessions = sorted(set(group))
        if len(sessions) <= per_class:
            raise ConfigError(
                f"--hide-sessions {per_class}: class {label!r} has {len(sessions)} labelled train session(s); keep at least one labelled"
            )
        hidden += rng.choice(sessions, size=per_class, replace=False).tolist()
    return rows[table["session_id"].isin(hidden).to_numpy()]


def protocol_rows(train: WindowDataset, spec: RunSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(source rows, labelled target rows, pair rows) of the train split under spec's protocol."""
    labelled, unlabelled = np.flatnonzero(train.labelled), np.flatnonzero(~train.labelled)
    if spec.protocol == "rig":
        hidden = hidden_session_rows(train, labelled, spec.hidden_sessions, spec.seed)
        labelled = np.setdiff1d(labelled, hidden)
        unlabelled = np.union1d(unlabelled, hidden)
        if len(unlabelled) == 0:
            raise ConfigError(rig_needs_pairs(spec.dataset))
    drawn = labelled[draw_labelled(train.labels(labelled), spec.labelled_per_class, spec.seed)]
    pairs = np.arange(len(train)) if spec.protocol == "paper" else unlabelled  # paper: every train window is a pair
    return labelled, drawn, pairs


def label_budget(train: WindowDataset, drawn: np.ndarray, spec: RunSpec) -> LabelBudget:
    """What was asked for and what the train split had: fewer labels than asked is said, not hidden."""
    counts = pd.Series(train.labels(drawn)).astype(str).value_counts()
    short = {k: int(v) for k, v in counts.items() if spec.labelled_per_class is not None and v < spec.labelled_per_class}
    available = ", ".join(f"{n} available for {label}" for label, n in sorted(short.items()))
    return LabelBudget(
        requested=spec.labelled_per_class,
        drawn={k: int(v) for k, v in sorted(counts.items())},
        warnings=(f"--labelled-per-class {spec.labelled_per_class}: only {available}",) if short else (),
    )


def decode_splits(
    version: DatasetVersion,
    transform: WindowTransform,
    on_window: Callable[[str, int, int], None] | None = None,
    *,
    with_val: bool = True,
    cache: Path | None = None,
) -> tuple[WindowDataset, WindowDataset | None, WindowDataset]:
    """(train with its unlabelled pairs, val or None, test), every window decoded through
    the DataLoader (or mapped from `cache`); val is None when not asked for or without
    labelled windows."""
    decoded: dict[str, WindowDataset | None] = {}
    for name in ("train", "val", "test") if with_val else ("train", "test"):
        ds = WindowDataset(version, transform, split=name, include_unlabelled=name == "train", cache=cache)
        if not ds.labelled.any():
            if name != "val":
                raise DatasetError(
                    f"{version.address}: the {name} split has no labelled windows; add sessions or check the splits (saeda dataset info)"
                )
            decoded[name] = None
            continue
        ds.decode(None if on_window is None else lambda done, n=name, d=ds: on_window(n, done, len(d)))
        decoded[name] = ds
    return decoded["train"], decoded.get("val"), decoded["test"]  # type: ignore[return-value]


def run_arrays(train: WindowDataset, test: WindowDataset, spec: RunSpec, val: WindowDataset | None = None) -> RunData:
    """Arrays of one run from decoded splits, under spec's protocol (see RunSpec). With
    every train label (labelled_per_class None) the val split's target windows decide
    when training stops; with a label budget they are not used (they would be more
    labels than the budget)."""
    source, drawn, pairs = protocol_rows(train, spec)
    rows = np.flatnonzero(val.labelled) if val is not None and spec.labelled_per_class is None else np.array([], int)
    validation = (val.arrays(spec.target, rows), val.labels(rows)) if len(rows) else None
    return RunData(
        xs=train.arrays(spec.source, source),
        ys=train.labels(source),
        xt=train.arrays(spec.target, drawn),
        yt=train.labels(drawn),
        xu=train.arrays(spec.target, pairs) if len(pairs) else None,
        xsp=train.arrays(spec.source, pairs) if len(pairs) else None,
        x_test=test.arrays(spec.target),
        y_test=test.labels(),
        test_table=test.table,
        labelled_rows=[int(i) for i in drawn],
        budget=label_budget(train, drawn, spec),
        train_sessions=sorted(set(train.table["session_id"])),
        validation=validation,
    )


def run_transform(version: DatasetVersion, spec: RunSpec) -> WindowTransform:
    return WindowTransform.for_version(version, sorted({spec.source, spec.target}), spec.view)


def write_json(path: Path, doc: dict[str, Any]) -> None:
    """`doc` as indented JSON in the file `path`, whole or absent (outputs.write_file)."""
    write_file(path, (json.dumps(doc, indent=2, default=_jsonable) + "\n").encode())


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON-able")


def run_config(version: DatasetVersion, spec: RunSpec, model: Any, data: RunData, transform: WindowTransform) -> RunConfig:
    trained_on = TrainedOn(
        address=str(version.address),
        version=version.version,
        content_key=version.content_key,
        task=version.task.name,
        kind=version.task.kind,
        window_params=version.window_params,
    )
    counts = {
        "source": len(data.ys),
        "target_labelled": len(data.yt),
        "target_unlabelled": 0 if data.xu is None else len(data.xu),
        "test": len(data.y_test),
    }
    return RunConfig(
        saeda_version=__version__,
        created=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        world_size=distributed.world_size(),
        spec=spec,
        trained_on=trained_on,
        method_class=type(model).__name__,
        hyper_parameters=model.settings.to_dict(),
        transform=transform,
        counts=counts,
        labelled_windows=tuple(data.labelled_rows),
        budget=data.budget,
        train_sessions=tuple(data.train_sessions),
    )


@dataclass
class RunResult:
    out: Path
    metrics: dict[str, Any]
    seconds: float
    files: list[str]


def fit_method(model: Any, data: RunData) -> Any:
    """Fit an unfitted method (`new_method`) on the run's arrays, pairs included."""
    return model.fit(data.xs, data.ys, data.xt, data.yt, data.xu, X_source_paired=data.xsp, validation=data.validation)


def train_run(
    spec: RunSpec,
    out: str | Path,
    *,
    progress: Any = None,
    on_window: Callable[[str, int, int], None] | None = None,
    pictures: bool = True,
    cache: Path | None = None,
) -> RunResult:
    """Train `spec` and write its run folder `out` (new, or an empty folder; checked
    before training, and appearing only when complete: see `main_rank_folder`);
    `cache`: a folder for decoded windows (see `WindowDataset`). Under torchrun every rank
    trains (saeda_model.distributed) and rank 0 alone writes the run folder; the others
    return files []."""
    from saeda_model.metrics import score, write_predictions

    if method_class(spec.method).fuses_sensors:  # fit(X_a, y, X_b): there is no source/target split to fit on
        raise ConfigError(f"--method {spec.method} needs both sensors at inference: it is the 'radar + lidar' column of `saeda sweep`")
    out = Path(out)
    started = time.perf_counter()
    with distributed.process_group(spec.params.get("device", "cpu")), main_rank_folder(out) as folder:
        version = open_release(spec.dataset)
        problem = version.task.kind
        check_pairs(version, spec)
        model = new_method(spec, problem, progress)
        transform = run_transform(version, spec)
        train, val, test = decode_splits(version, transform, on_window, with_val=spec.labelled_per_class is None, cache=cache)
        data = run_arrays(train, test, spec, val)
        fit_method(model, data)
        model.inputs = transform.to_dict()
        y_pred = model.predict(data.x_test)
        metrics = score(problem, data.y_test, y_pred) | {"fit_seconds": round(time.perf_counter() - started, 2)}
        features = model.embed_target(data.x_test)
        scenes = shared_scene_notes(data.train_sessions, data.test_table["session_id"])
        metrics["warnings"] = [*data.budget.warnings, *scenes.pop("warnings"), *collapse_warnings(problem, y_pred)]
        metrics |= scenes
        if model.trains_on_source_only:  # a low score that is the expected one, said as such
            metrics["warnings"].append(source_only_note(spec.source, spec.target, problem, len(set(data.y_test.tolist()))))
        if folder is None:
            return RunResult(out, metrics, time.perf_counter() - started, [])
        try:
            write_json(folder / CONFIG, run_config(version, spec, model, data, transform).to_json())
            write_json(folder / METRICS, metrics)
            write_predictions(folder / PREDICTIONS, data.test_table, data.y_test, y_pred, version.task.unit)
            model.save(folder / CHECKPOINT)
            if pictures:
                from saeda_model.pictures import run_pictures

                context = f"{spec.method} {spec.source} -> {spec.target}, {version.address}"
                run_pictures(folder, problem, type(model).__name__, data, y_pred, features, metrics, context)
        except OSError as e:  # a full disk, mostly
            raise DiskError(f"--out {out}: writing the run failed ({e.strerror or e}); free some space or pick another folder") from e
    files = sorted(p.name for p in out.iterdir())
    return RunResult(out, metrics, time.perf_counter() - started, files)


@contextlib.contextmanager
def main_rank_folder(out: Path) -> Iterator[Path | None]:
    """On rank 0, a new folder beside `out` to write the run into (outputs.whole_folder:
    made before training, so an unwritable --out fails first; renamed to `out` when complete,
    removed if the run fails); the other ranks of a torchrun job check --out as rank 0 does
    (so they fail alike) and get None: they never create or touch it."""
    check_out(out)
    if distributed.is_main():
        with whole_folder(out, option="--out") as folder:
            yield folder
        return
    yield None


def check_out(out: Path) -> None:
    """Refuse an --out that is not a new (or empty) folder."""
    if (out / CONFIG).exists():
        raise ConfigError(f"--out {out}: already holds a run; pick a new folder")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise ConfigError(f"--out {out}: exists and is not empty (not a folder, or holds other files); pick a new folder")
