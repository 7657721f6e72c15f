"""Typed method settings: every method's keywords are a frozen dataclass, checked when made."""

from __future__ import annotations

import dataclasses
import json

import pytest

from saeda_collect.errors import ConfigError
from saeda_model import Method, MethodSettings, Model, ModelError
from saeda_model.methods.checkpoint import CHECKPOINT_FORMAT
from saeda_model.methods.registry import METHODS
from saeda_model.methods.settings import kinds
from saeda_model.run import new_method
from saeda_model.run_config import RunSpec, method_class

pytestmark = pytest.mark.train
CLASSES = {name: method_class(name) for name in METHODS}


@pytest.mark.parametrize("name", METHODS)
def test_every_method_has_typed_settings_that_round_trip_through_json(name: str) -> None:
    cls = CLASSES[name]
    model = cls()
    assert isinstance(model, Model) and isinstance(model.settings, cls.settings_type)
    assert issubclass(cls.settings_type, MethodSettings) and set(kinds(cls.settings_type).values()) <= {str, int, float, bool}
    stored = json.loads(json.dumps(model.settings.to_dict()))
    assert cls(**stored).settings == model.settings
    with pytest.raises(dataclasses.FrozenInstanceError):
        model.settings.seed = 1  # type: ignore[misc]


@pytest.mark.parametrize("name", METHODS)
def test_a_value_of_the_wrong_type_is_refused_by_its_name(name: str) -> None:
    cls = CLASSES[name]
    for setting in cls.settings_type.names():
        with pytest.raises(ModelError, match=rf"^{setting}=\[1\]: expected"):
            cls(**{setting: [1]})


def test_unknown_settings_are_named_with_the_known_ones() -> None:
    with pytest.raises(ModelError, match=r"^colour: not a setting of SAEDA \(its settings: task, .*beta"):
        CLASSES["saeda"](colour="red")
    with pytest.raises(ModelError, match="not a setting of CORAL"):
        CLASSES["coral"](beta=0.5)  # SAEDA's, not CORAL's


def test_an_int_for_a_float_is_stored_as_a_float_and_a_bool_is_no_number() -> None:
    settings = CLASSES["saeda"](beta=1, lr=1).settings
    assert type(settings.beta) is float and settings.beta == 1.0 and type(settings.lr) is float
    with pytest.raises(ModelError, match="^bottleneck=True: expected int"):
        CLASSES["saeda"](bottleneck=True)


@pytest.mark.parametrize(
    ("name", "values", "message"),
    [
        ("saeda", {"finetune_lr": 0.0}, "finetune_lr=0.0: must be > 0"),
        ("saeda", {"head_max_epochs": 0}, "head_max_epochs=0: must be >= 1"),
        ("distill", {"batch_size": 0}, "batch_size=0: must be >= 1"),
        ("dann", {"val_fraction": 1.0}, r"val_fraction=1.0: must be in \[0, 1\)"),
        ("vada", {"vat_xi": 0.0}, "vat_xi=0.0: must be > 0"),
        ("target-only", {"device": "toaster"}, "device='toaster': not a torch device"),
    ],
)
def test_values_out_of_range_are_refused_by_name(name: str, values: dict, message: str) -> None:
    with pytest.raises(ModelError, match=f"^{message}"):
        CLASSES[name](**values)


def test_param_errors_name_the_method_and_the_setting() -> None:
    with pytest.raises(ConfigError, match="^--param for saeda: colour: not a setting of SAEDA"):
        new_method(RunSpec(dataset="ds@1.0.0", params={"colour": "red"}), "classification")
    with pytest.raises(ConfigError, match="^--param for coral: coral_weight=-1.0: must be >= 0"):
        new_method(RunSpec(dataset="ds@1.0.0", method="coral", params={"coral_weight": -1}), "classification")


def test_epochs_caps_the_stages_each_method_has() -> None:
    saeda = RunSpec(dataset="ds@1.0.0", epochs=3).method_settings(CLASSES["saeda"], "classification")
    coral = RunSpec(dataset="ds@1.0.0", method="coral", epochs=3).method_settings(CLASSES["coral"], "classification")
    assert saeda["max_epochs"] == saeda["head_max_epochs"] == 3
    assert coral["max_epochs"] == 3 and "head_max_epochs" not in coral
    assert issubclass(CLASSES["saeda"], Method) and not issubclass(CLASSES["fusion"], Method)


@pytest.mark.parametrize("name", METHODS)
def test_one_sensor_on_both_sides_is_for_a_method_that_trains_on_the_target_only(name: str) -> None:
    def spec() -> RunSpec:
        return RunSpec(dataset="ds@1.0.0", source="radar", target="radar", method=name)

    if CLASSES[name].trains_on_target_only:  # the class says so, not its name
        assert spec().method == name
    else:
        with pytest.raises(ConfigError, match="are both 'radar'"):
            spec()


def test_the_checkpoint_loader_knows_the_registered_classes() -> None:
    doc = {"format": CHECKPOINT_FORMAT, "method": "Magic", "config": {}, "fitted": {}, "weights": {}}
    with pytest.raises(
        ModelError,
        match=r"'Magic', which is no saeda method \(known: APE, CORAL, DANN, Distill, Fusion, SAEDA, SourceOnly, TargetOnly, VADA\)",
    ):
        Model.from_checkpoint(doc)
