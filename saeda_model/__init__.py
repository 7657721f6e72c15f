"""saeda_model: the trainer side of saeda (SAEDA and its baselines).

    from saeda_model import SAEDA
    m = SAEDA(task="classification", bottleneck=100, beta=0.25, seed=0)
    m.fit(X_source, y_source, X_target_labelled, y_target_labelled)
    y_hat = m.predict(X_target)
"""

from saeda_model.methods.base import Method, ModelError
from saeda_model.methods.distill import Distill
from saeda_model.methods.fusion import Fusion
from saeda_model.methods.saeda import SAEDA
from saeda_model.methods.source_only import SourceOnly
from saeda_model.methods.target_only import TargetOnly
from saeda_model.training import TrainConfig

__all__ = ["SAEDA", "Distill", "Fusion", "Method", "ModelError", "SourceOnly", "TargetOnly", "TrainConfig"]
