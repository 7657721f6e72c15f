"""Formats on disk do not change: what main wrote on 2026-12-24 still reads.

tests/golden/main-2026-12-24 holds, as written by that day's main (before the stored
documents became typed records): a simulated 6 s session folder, the dataset it and an
unlabelled session were added to (an Icechunk repository, tagged 1.0.0), that version's
pack, and a run folder (config.json, metrics.json, model.pt of a SAEDA lidar -> radar fit
on another small simulated dataset). Every reader of each is run on it here.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from saeda_collect.dataset.reader import open_version
from saeda_collect.session.catalog import describe
from saeda_collect.session.reader import Session
from saeda_collect.session.verify import verify
from saeda_collect.windows import compute_windows

GOLDEN = Path(__file__).parent / "golden" / "main-2026-12-24"
SESSION_ID = "floor-tiles-20261224T102729-85fb72"
UNLABELLED_ID = "floor-unlabelled-20261224T102731-4ab1d3"


@pytest.fixture
def golden(tmp_path: Path) -> Path:
    """A copy: readers must not need to write, and a test must not change the fixtures."""
    return Path(shutil.copytree(GOLDEN, tmp_path / "golden"))


def test_the_session_folder_reads_and_verifies(golden: Path) -> None:
    info = describe(golden / "session")
    assert (info["session_id"], info["status"], info["task"], info["label"]) == (SESSION_ID, "complete", "floor", "tiles")
    assert info["sensors"]["lidar"]["shape"] == [60, 160] and info["sensors"]["lidar"]["invalid_min"] == 65300
    assert info["sensors"]["radar"]["units"] == "power" and info["sensors"]["radar"]["frames"] > 0
    assert verify(golden / "session") == []
    session = Session(golden / "session")
    assert len(compute_windows(session)) == 1
    assert session.frames("lidar")[:2].shape == (2, 60, 160)


@pytest.mark.parametrize("where", ["dataset@1.0.0", "dataset-1.0.0.zarr.zip"])
def test_the_dataset_and_its_pack_read(golden: Path, where: str) -> None:
    version = open_version(str(golden / where))
    assert version.sessions() == [SESSION_ID, UNLABELLED_ID]
    table = version.window_table(include_unlabelled=True)
    assert list(table["label"].fillna("none")) == ["tiles", "none"]
    assert set(table["split"]) == {"train"}
    frames = version.window_frames(SESSION_ID, 0)
    assert frames["lidar"].shape[1:] == (60, 160) and frames["radar"].dtype == np.uint8
    assert version.label_policy == "mixed"
    in_dataset = version.session(SESSION_ID)
    assert in_dataset.label == "tiles" and in_dataset.fps("lidar") == 17.0


def test_the_folder_and_the_pack_hold_the_same_windows(golden: Path) -> None:
    folder = open_version(str(golden / "dataset@1.0.0")).window_table(include_unlabelled=True)
    pack = open_version(str(golden / "dataset-1.0.0.zarr.zip")).window_table(include_unlabelled=True)
    assert folder.equals(pack)


@pytest.mark.train
def test_the_run_folder_loads_and_predicts(golden: Path) -> None:
    from saeda_model.run_config import read_run_config
    from saeda_model.window_predictions import predict_windows

    config = read_run_config(golden / "run")
    assert config.spec.method == "saeda" and config.transform is not None and config.transform.sensors["radar"].frame_shape == (61, 96)
    assert config.trained_on.task == "floor" and config.budget is not None and config.budget.drawn == {"thin_carpet": 2, "tiles": 2}
    session = open_version(str(golden / "dataset-1.0.0.zarr.zip")).session(SESSION_ID)
    predictions = predict_windows(str(golden / "run"), session)
    assert len(predictions) == 1
    assert predictions[0].label in {"tiles", "thin_carpet"} and 0.0 <= predictions[0].confidence <= 1.0
    assert json.loads((golden / "run" / "metrics.json").read_text())["n"] == 4
