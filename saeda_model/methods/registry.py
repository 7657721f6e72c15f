"""Every method by its command-line name: the one list that `saeda train` and `saeda sweep`
(their help and checks), the run folder and the checkpoint loader read.

A class is imported when first asked for, so the commands' help works on a lab install
(no torch) and a method whose packages are missing leaves the others usable. What a
method can do is the class's to say (`Model`'s capability attributes), not its name's.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

# CLI name -> "module:Class"
METHODS: dict[str, str] = {
    "saeda": "saeda_model.methods.saeda:SAEDA",
    "target-only": "saeda_model.methods.target_only:TargetOnly",
    "source-only": "saeda_model.methods.source_only:SourceOnly",
    "coral": "saeda_model.methods.coral:CORAL",
    "dann": "saeda_model.methods.dann:DANN",
    "vada": "saeda_model.methods.vada:VADA",
    "ape": "saeda_model.methods.ape:APE",
    "distill": "saeda_model.methods.distill:Distill",
    "fusion": "saeda_model.methods.fusion:Fusion",
}


class UnknownMethod(LookupError):
    """A name that is no registered method, or one whose class cannot be imported here."""


def registered_class(name: str) -> type[Any]:
    """The class behind a CLI name, e.g. 'saeda' -> SAEDA."""
    if name not in METHODS:
        raise UnknownMethod(f"{name!r}: use one of {', '.join(METHODS)}")
    module, cls = METHODS[name].split(":")
    try:
        found: type[Any] = getattr(import_module(module), cls)
    except (ImportError, AttributeError) as e:
        raise UnknownMethod(f"{name!r}: {module}.{cls} is not available in this install ({e})") from e
    return found


def class_names() -> dict[str, str]:
    """Class name (as a checkpoint stores it, e.g. 'SAEDA') -> CLI name."""
    return {path.partition(":")[2]: name for name, path in METHODS.items()}
