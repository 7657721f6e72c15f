"""One resolver names what a TARGET is, for every command."""

from __future__ import annotations

import pytest
from dataset_helpers import build_dataset

from saeda_collect.addresses import DATASET, PACK, SESSION, VERSION, resolve
from saeda_collect.dataset import open_version
from saeda_collect.dataset.labels import open_label_target
from saeda_collect.errors import DatasetError, LabelError


def test_every_kind_of_target_is_named_once(tmp_path):
    ds, sessions = build_dataset(tmp_path, ["tiles"], 12.0)
    assert resolve(sessions[0]).kind == SESSION
    assert resolve(ds).kind == DATASET and not resolve(ds).released
    named = resolve(f"{ds}@1.0.0")
    assert (named.kind, named.path, named.version, named.released) == (VERSION, ds, "1.0.0", True)
    assert resolve(tmp_path / "x.zarr.zip").kind == PACK  # named even before it exists: opening it says what is wrong
    (tmp_path / "a@b" / "c").mkdir(parents=True)
    assert resolve(f"{tmp_path}/a@b/c").kind == DATASET  # an @ inside a folder name is no tag
    with pytest.raises(LabelError, match="no such session folder, dataset"):
        open_label_target(str(tmp_path / "missing"))
    with pytest.raises(DatasetError, match="a session folder, not a dataset"):
        open_version(str(sessions[0]))
