"""The baselines, all with SAEDA's fit / predict / embed_target (see methods/base.py).

SourceOnly and TargetOnly are the no-adaptation references; CORAL, DANN, VADA and
APE adapt a source and a target encoder into one shared bottleneck and head.
"""

from saeda_model.methods.ape import APE
from saeda_model.methods.coral import CORAL
from saeda_model.methods.dann import DANN
from saeda_model.methods.source_only import SourceOnly
from saeda_model.methods.target_only import TargetOnly
from saeda_model.methods.vada import VADA

__all__ = ["APE", "CORAL", "DANN", "SourceOnly", "TargetOnly", "VADA"]
