"""What decides a run (`RunSpec`) and the record of a trained run that its folder's
config.json holds (`RunConfig`): parsed once, every field checked, written back as read.

    config = read_run_config("runs/saeda-5")     # ConfigError naming the file and the field
    config.spec.target, config.trained_on.task, config.train_sessions

Runs of the format saeda-run/1 written before a field existed read with that field None:
`world_size`, `trained_on.content_key`, `transform`, `budget` and `train_sessions`.
"""

from __future__ import annotations

import dataclasses
import json
import reprlib
import types
import typing
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from saeda_collect.errors import ConfigError, SaedaError
from saeda_collect.records.dataset import WindowParams
from saeda_collect.records.fields import list_of, mapping, number, text
from saeda_model.methods.model import Model
from saeda_model.methods.registry import METHODS, UnknownMethod, registered_class
from saeda_model.transform import ViewSpec, WindowTransform

CONFIG = "config.json"
RUN_FORMAT = "saeda-run/1"
PROTOCOLS = ("paper", "rig")
EPOCH_CAPS = ("max_epochs", "head_max_epochs")  # constructor arguments that --epochs caps


def method_class(name: str) -> type[Model]:
    """The class behind a CLI method name (methods/registry.py), e.g. 'saeda' -> SAEDA."""
    try:
        return registered_class(name)
    except UnknownMethod as e:
        raise ConfigError(f"--method {e}") from e


@dataclass(frozen=True, kw_only=True)
class RunSpec:
    """Everything that decides a run.

    protocol "paper": every source label; `labelled_per_class` target labels per class
    drawn from the train split; every train-split window (unlabelled ones too) is a
    pair, its target label hidden. "rig": the labelled sessions give the source
    labels and up to `labelled_per_class` target labels per class (None: all); only the
    unlabelled windows are pairs, plus the windows of `hidden_sessions` labelled train
    sessions per class whose labels are hidden (to measure what pairs are worth
    against labels on data that has both).
    """

    dataset: str
    source: str = "lidar"
    target: str = "radar"
    method: str = "saeda"
    labelled_per_class: int | None = 5  # None: every train-split target label
    seed: int = 0
    epochs: int | None = None  # cap on epochs per stage (None: the method's default)
    view: ViewSpec = ViewSpec()
    params: dict[str, Any] = field(default_factory=dict)  # extra method settings
    protocol: str = "paper"
    hidden_sessions: int = 0

    def __post_init__(self) -> None:
        if self.labelled_per_class is not None and self.labelled_per_class < 1:
            raise ConfigError(f"--labelled-per-class {self.labelled_per_class}: must be >= 1")
        if self.source == self.target and not method_class(self.method).trains_on_target_only:
            raise ConfigError(f"--source and --target are both {self.source!r}: name two different sensors")
        if self.protocol not in PROTOCOLS:
            raise ConfigError(f"--protocol {self.protocol!r}: use one of {', '.join(PROTOCOLS)}")
        if self.hidden_sessions < 0 or (self.hidden_sessions and self.protocol != "rig"):
            raise ConfigError(f"--hide-sessions {self.hidden_sessions}: a count >= 0, with --protocol rig only")

    def method_settings(self, cls: type[Model], problem: str) -> dict[str, Any]:
        """The settings `cls` is built with for `problem` ("classification" | "regression",
        the settings' `task`); `epochs` caps every stage its settings have."""
        settings = {"task": problem, "seed": self.seed} | self.params
        if self.epochs:
            settings |= {k: self.epochs for k in EPOCH_CAPS if k in cls.settings_type.names()}
        return settings

    def to_dict(self) -> dict[str, Any]:
        return asdict(self) | {"view": self.view.to_dict()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RunSpec:
        """A spec this code wrote (a sweep's cells); a stored one goes through `parse`."""
        return cls(**(d | {"view": ViewSpec.from_dict(d["view"])}))

    @classmethod
    def parse(cls, spec: Any, field: str) -> RunSpec:
        """Every field of a stored spec, of its annotated type, and a spec that RunSpec accepts."""
        hints = typing.get_type_hints(cls)
        spec = mapping(spec, field, ConfigError)
        odd = sorted(set(spec) ^ set(hints))
        if odd:
            raise ConfigError(f"{field}.{odd[0]}: {'not a field of a run spec' if odd[0] in spec else 'missing'}")
        for key, hint in hints.items():
            if not _fits(spec[key], hint):
                raise ConfigError(f"{field}.{key}: {reprlib.repr(spec[key])}, expected {getattr(hint, '__name__', hint)}")
        if spec["method"] not in METHODS:
            raise ConfigError(f"{field}.method: {spec['method']!r}, expected one of {', '.join(METHODS)}")
        return cls(**(spec | {"view": ViewSpec.from_dict(spec["view"], field=f"{field}.view")}))


def _fits(value: Any, hint: Any) -> bool:
    """isinstance for RunSpec's annotations: `X | None`, `dict[...]`, a dataclass (written as
    its dict); a bool is no int."""
    if isinstance(hint, types.UnionType):
        return any(_fits(value, h) for h in typing.get_args(hint))
    kind = typing.get_origin(hint) or (dict if dataclasses.is_dataclass(hint) else hint)
    return isinstance(value, kind) and (kind is bool or not isinstance(value, bool))


@dataclass(frozen=True, kw_only=True)
class TrainedOn:
    """The dataset version a run trained on (config.json "dataset")."""

    address: str  # stored as "target": the dataset address the run was given
    version: str
    content_key: str | None  # None: a run written before it was recorded
    task: str  # the task's name (floor, sandpaper)
    kind: str  # classification | regression
    window_params: WindowParams

    @classmethod
    def parse(cls, doc: Any, field: str) -> TrainedOn:
        doc = mapping(doc, field, ConfigError)
        content_key = doc.get("content_key")
        return cls(
            address=text(doc.get("target"), f"{field}.target", ConfigError),
            version=text(doc.get("version"), f"{field}.version", ConfigError),
            content_key=None if content_key is None else text(content_key, f"{field}.content_key", ConfigError),
            task=text(doc.get("task"), f"{field}.task", ConfigError, expected="the task name"),
            kind=text(doc.get("kind"), f"{field}.kind", ConfigError),
            window_params=WindowParams.parse(doc.get("window_params"), f"{field}.window_params", ConfigError),
        )

    def to_json(self) -> dict[str, Any]:
        doc = {
            "target": self.address,
            "version": self.version,
            "content_key": self.content_key,
            "task": self.task,
            "kind": self.kind,
            "window_params": self.window_params.to_dict(),
        }
        return {k: v for k, v in doc.items() if v is not None}


@dataclass(frozen=True, kw_only=True)
class RunConfig:
    """A trained run's config.json: what decided it, what it trained on, what it drew."""

    saeda_version: str
    created: str  # UTC, ISO 8601
    world_size: int | None  # torchrun processes; None: a run written before it was recorded
    spec: RunSpec
    trained_on: TrainedOn
    method_class: str
    hyper_parameters: dict[str, Any]  # the method's settings, as settings.to_dict() wrote them
    transform: WindowTransform | None
    counts: dict[str, int]  # windows per role: source, target_labelled, target_unlabelled, test
    labelled_windows: tuple[int, ...]  # train-split rows whose target label the method saw
    budget: LabelBudget | None  # None: a run written before it was recorded
    train_sessions: tuple[str, ...] | None  # None: a run written before it was recorded

    @classmethod
    def from_json(cls, doc: Any, path: Path) -> RunConfig:
        """The record of a config.json document; ConfigError '<path>: <field>: ...'."""
        try:
            return cls._parse(mapping(doc, "document", ConfigError))
        except SaedaError as e:
            raise ConfigError(f"{path}: {e}") from e

    @classmethod
    def _parse(cls, doc: dict[str, Any]) -> RunConfig:
        if doc.get("format") != RUN_FORMAT:
            raise ConfigError(f"format {doc.get('format')!r}, expected {RUN_FORMAT!r}")
        transform = doc.get("transform")
        return cls(
            saeda_version=text(doc.get("saeda_version"), "saeda_version", ConfigError),
            created=text(doc.get("created"), "created", ConfigError),
            world_size=_optional(doc, "world_size", lambda v, f: number(v, f, ConfigError, positive=True, integer=True)),
            spec=RunSpec.parse(doc.get("spec"), "spec"),
            trained_on=TrainedOn.parse(doc.get("dataset"), "dataset"),
            method_class=text(doc.get("method_class"), "method_class", ConfigError),
            hyper_parameters=mapping(doc.get("hyper_parameters"), "hyper_parameters", ConfigError),
            transform=None if transform is None else WindowTransform.from_dict(mapping(transform, "transform", ConfigError)),
            counts=_counts(doc.get("counts"), "counts"),
            labelled_windows=list_of(doc.get("labelled_windows"), int, "labelled_windows", ConfigError, expected="a list of integers"),
            budget=LabelBudget.parse(doc) if "labelled_per_class_drawn" in doc else None,
            train_sessions=_optional(doc, "train_sessions", lambda v, f: list_of(v, str, f, ConfigError, expected="a list of session ids")),
        )

    def to_json(self) -> dict[str, Any]:
        doc = {
            "format": RUN_FORMAT,
            "saeda_version": self.saeda_version,
            "created": self.created,
            "world_size": self.world_size,
            "spec": self.spec.to_dict(),
            "dataset": self.trained_on.to_json(),
            "method_class": self.method_class,
            "hyper_parameters": self.hyper_parameters,
            "transform": None if self.transform is None else self.transform.to_dict(),
            "counts": dict(self.counts),
            "labelled_windows": list(self.labelled_windows),
            "train_sessions": None if self.train_sessions is None else list(self.train_sessions),
        }
        # A field a run never recorded stays absent, as it was.
        return {k: v for k, v in doc.items() if v is not None} | ({} if self.budget is None else self.budget.to_json())


@dataclass(frozen=True, kw_only=True)
class LabelBudget:
    """The target labels a run asked for and those the train split had (stored at the top
    of config.json): fewer labels than asked for is said, not hidden."""

    requested: int | None  # labels per class asked for; None: every one
    drawn: dict[str, int]  # labels drawn, per class
    warnings: tuple[str, ...] = ()  # the classes that had fewer than asked for

    @classmethod
    def parse(cls, doc: Mapping[str, Any]) -> LabelBudget:
        requested = doc.get("labelled_per_class_requested")
        return cls(
            requested=None if requested is None else number(requested, "labelled_per_class_requested", ConfigError, integer=True),
            drawn=_counts(doc["labelled_per_class_drawn"], "labelled_per_class_drawn"),
            warnings=list_of(doc.get("warnings", []), str, "warnings", ConfigError, expected="a list of strings"),
        )

    def to_json(self) -> dict[str, Any]:
        doc = {"labelled_per_class_requested": self.requested, "labelled_per_class_drawn": dict(self.drawn)}
        return doc | ({"warnings": list(self.warnings)} if self.warnings else {})


def _optional(doc: Mapping[str, Any], key: str, parse: Any) -> Any:
    return None if doc.get(key) is None else parse(doc[key], key)


def _counts(doc: Any, field: str) -> dict[str, int]:
    return {key: number(value, f"{field}.{key}", ConfigError, integer=True) for key, value in mapping(doc, field, ConfigError).items()}


def read_run_config(run_dir: str | Path) -> RunConfig:
    """The record of `run_dir`'s config.json; ConfigError naming the file and the field."""
    path = Path(run_dir) / CONFIG
    if not path.is_file():
        raise ConfigError(f"{run_dir}: not a run folder (no {CONFIG}); train one with `saeda train ... --out {run_dir}`")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ConfigError(f"{path}: not a JSON document in UTF-8 ({e}); the run folder is damaged") from e
    if not isinstance(doc, dict):
        raise ConfigError(f"{path}: not a JSON object; the run folder is damaged")
    return RunConfig.from_json(doc, path)
