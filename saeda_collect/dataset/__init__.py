"""Versioned datasets on Icechunk: sessions in, tagged versions out, packs and exports."""

from saeda_collect.dataset.add import AddReport, add_sessions
from saeda_collect.dataset.reader import DatasetSession, DatasetVersion, open_version
from saeda_collect.dataset.repo import SplitParams, init_dataset
from saeda_collect.dataset.versions import VersionInfo, list_versions, tag_version

__all__ = [
    "AddReport",
    "DatasetSession",
    "DatasetVersion",
    "SplitParams",
    "VersionInfo",
    "add_sessions",
    "init_dataset",
    "list_versions",
    "open_version",
    "tag_version",
]
