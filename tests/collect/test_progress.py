"""Long library calls report progress through a callback object and print nothing themselves."""

from __future__ import annotations

from collections import defaultdict

import pytest
from dataset_helpers import make_session

from saeda_collect.dataset import add_sessions, init_dataset, tag_version
from saeda_collect.dataset.hdf5 import export_hdf5, import_hdf5
from saeda_collect.dataset.pack import pack_version
from saeda_collect.review import open_review, write_review


class Recorded:
    """A Progress that keeps every task's total and what was reported done."""

    def __init__(self) -> None:
        self.totals: dict[str, float] = {}
        self.done: dict[str, float] = defaultdict(float)

    def task(self, description: str, total: float):
        self.totals[description] = total
        return lambda n: self.done.__setitem__(description, self.done[description] + n)

    def finished(self) -> bool:
        return bool(self.totals) and all(self.done[d] == t for d, t in self.totals.items())


@pytest.mark.slow
def test_add_tag_pack_export_import_and_review_report_every_unit_and_print_nothing(tmp_path, capsys):
    sessions = [make_session(tmp_path / "s", label, 12.0, seed=i) for i, label in enumerate(["tiles", "leather"])]
    ds = tmp_path / "ds"
    init_dataset(ds, "floor")
    calls = {name: Recorded() for name in ("add", "tag", "pack", "export", "import", "review")}
    add_sessions(ds, sessions, progress=calls["add"])
    tag_version(ds, "1.0.0", "first", progress=calls["tag"])
    pack_version(f"{ds}@1.0.0", tmp_path / "ds.zarr.zip", progress=calls["pack"])
    export_hdf5(f"{ds}@1.0.0", tmp_path / "ds.h5", progress=calls["export"])
    import_hdf5(tmp_path / "ds.h5", tmp_path / "copy", progress=calls["import"])
    write_review(open_review(f"{ds}@1.0.0", session_id=None), tmp_path / "r.rrd", progress=calls["review"])
    assert all(c.finished() for c in calls.values()), {n: (c.totals, dict(c.done)) for n, c in calls.items()}
    frames = sum(12 * 17 + 12 * 8 for _ in sessions)  # lidar 17 fps, radar 8 fps
    assert calls["add"].totals == {"adding sessions (frames)": frames}
    assert calls["import"].totals == {"importing": 2} and calls["export"].totals == {"exporting": 2}
    assert set(calls["review"].totals) == {"lidar frames", "radar frames"}
    out = capsys.readouterr()
    assert out.out == "" and out.err == ""
