"""TargetOnly: the same encoder + head trained only on the labelled target windows.

The baseline SAEDA must beat when target labels are few: it uses no source data
at all (the source arguments of `fit` are accepted for the common signature and
only checked). Unlabelled target windows only enter the target's input scaling.
"""

from __future__ import annotations

from saeda_model.methods.source_only import OneDomainMethod


class TargetOnly(OneDomainMethod):
    """Supervised on the labelled target windows alone."""

    trains_on_target_only = True
