"""saeda_model: the trainer side of saeda (SAEDA and its baselines).

    from saeda_model import SAEDA
    m = SAEDA(task="classification", bottleneck=100, beta=0.25, seed=0)
    m.fit(X_source, y_source, X_target_labelled, y_target_labelled)
    y_hat = m.predict(X_target)

The names below load on first use (PEP 562), so that `saeda --help` and the command
registration (`saeda_model.cli`) work on a lab install without torch.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

_EXPORTS = {
    "Method": "saeda_model.methods.base",
    "MethodSettings": "saeda_model.methods.settings",
    "Model": "saeda_model.methods.model",
    "ModelError": "saeda_model.methods.checks",
    "Distill": "saeda_model.methods.distill",
    "Fusion": "saeda_model.methods.fusion",
    "SAEDA": "saeda_model.methods.saeda",
    "SourceOnly": "saeda_model.methods.source_only",
    "TargetOnly": "saeda_model.methods.target_only",
    "TrainConfig": "saeda_model.training",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'saeda_model' has no attribute {name!r}")
    return getattr(import_module(_EXPORTS[name]), name)
