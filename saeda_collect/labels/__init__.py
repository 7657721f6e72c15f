"""Labels of windows, with the history of every change (who, when, old, new)."""

from saeda_collect.labels.csvfile import read_label_csv
from saeda_collect.labels.session_store import SessionLabels, load_session_labels, save_session_labels
from saeda_collect.labels.state import (
    LabelChange,
    LabelRequest,
    LabelState,
    LabelTarget,
    apply_changes,
    plan_changes,
    set_labels,
)

__all__ = [
    "LabelChange",
    "LabelRequest",
    "LabelState",
    "LabelTarget",
    "SessionLabels",
    "apply_changes",
    "load_session_labels",
    "plan_changes",
    "read_label_csv",
    "save_session_labels",
    "set_labels",
]
