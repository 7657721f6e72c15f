"""`sweep --resume` reads cells.csv as untrusted input (issue 20 part 5): every junk file or
row is one line naming the file, the row and the field, before any fit or any read of the
dataset; a row that is merely missing is fitted again.

The sweep reads its folder before it opens the dataset, so these tests need neither a
dataset nor a fit: the grid.json is the one this grid writes, the cells.csv is what a
finished in-process sweep of it writes (scores made up), then damaged.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pandas as pd
import pytest
from cli_checks import refused

from saeda_collect.errors import ConfigError
from saeda_model import sweep
from saeda_model.options import view_spec
from saeda_model.sweep import GRID, SweepGrid, finished_rows, grid_cells

ARGS = ["--methods", "target-only,coral", "--budgets", "1,2", "--seeds", "2", "--directions", "lidar->radar", "--no-columns"]
DATASET = "nowhere/ds@1.0.0"  # never opened: the folder is refused first


def the_grid() -> SweepGrid:
    """The grid `saeda sweep DATASET ARGS` parses (the command's default view: 32x32 meanstd)."""
    return SweepGrid.parse(DATASET, "target-only,coral", "1,2", 2, "lidar->radar", columns=False, view=view_spec("meanstd", "32x32"))


@pytest.fixture
def out(tmp_path) -> Path:
    """A sweep folder holding every cell of the grid, as an in-process sweep writes it."""
    grid, folder = the_grid(), tmp_path / "sweep"
    folder.mkdir()
    (folder / GRID).write_text(json.dumps(sweep._grid_doc(grid)))
    rows = [
        dict(zip(("direction", "method", "budget", "seed"), c.key, strict=True))
        | {"score": 0.5 + 0.01 * i, "macro_f1": 0.4, "seconds": 1.0}
        for i, c in enumerate(grid_cells(grid))
    ]
    pd.DataFrame(rows).to_csv(folder / "cells.csv", index=False)
    return folder


def edit_lines(out: Path, change) -> None:
    lines = (out / "cells.csv").read_text().splitlines()
    (out / "cells.csv").write_text("\n".join(change(lines)) + "\n")


JUNK = {
    "duplicated and deleted rows": (lambda lines: lines[:2] + lines[1:2] + lines[3:], ["row 2", "repeats", "row 1"]),
    "a method not in the grid": (
        lambda lines: [lines[0], lines[1].replace("target-only", "dann"), *lines[2:]],
        ["row 1", "dann", "not one of this sweep"],
    ),
    "a seed not in the grid": (lambda lines: [lines[0], lines[1].replace(",1,0,", ",1,7,"), *lines[2:]], ["row 1", "seed 7"]),
    "a missing column": (lambda lines: [",".join(line.split(",")[:4] + line.split(",")[5:]) for line in lines], ["lacks column 'score'"]),
    "a budget x": (lambda lines: [lines[0], lines[1].replace(",1,0,", ",x,0,"), *lines[2:]], ["row 1", "budget 'x'", "whole number"]),
    "a text score": (lambda lines: [lines[0], lines[1].replace("0.5,", "good,"), *lines[2:]], ["row 1", "score 'good'", "not a number"]),
    "an empty file": (lambda lines: [""], ["no header row"]),
    "a short row": (lambda lines: [lines[0], "lidar -> radar,coral", *lines[2:]], ["row 1", "2 fields"]),
    "a repeated column": (lambda lines: [lines[0] + ",score", *(line + ",0.1" for line in lines[1:])], ["'score' twice"]),
}


@pytest.mark.parametrize("case", sorted(JUNK))
def test_junk_in_cells_csv_is_one_line_naming_the_row_before_any_fit(out, case, monkeypatch):
    change, names = JUNK[case]
    edit_lines(out, change)
    monkeypatch.setattr(sweep, "fit_cell", lambda *a: pytest.fail("fitted a cell from a junk cells.csv"))
    refused(["sweep", DATASET, *ARGS, "--out", out, "--resume"], [str(out / "cells.csv"), *names])


def test_random_bytes_in_cells_csv_are_one_line(out):
    (out / "cells.csv").write_bytes(bytes(range(256)) * 4)
    refused(["sweep", DATASET, *ARGS, "--out", out, "--resume"], [str(out / "cells.csv"), "not the text a sweep writes"])


def test_a_deleted_row_is_the_one_cell_fitted_again(out):
    edit_lines(out, lambda lines: lines[:3] + lines[4:])
    kept = finished_rows(out, the_grid(), resume=True)
    keys = [c.key for c in grid_cells(the_grid())]
    assert [(r["direction"], r["method"], r["budget"], r["seed"]) for r in kept] == keys[:2] + keys[3:]
    assert kept[0] == {
        "direction": "lidar -> radar",
        "method": "target-only",
        "budget": 1,
        "seed": 0,
        "score": 0.5,
        "macro_f1": 0.4,
        "seconds": 1.0,
    }


def test_failed_rows_are_fitted_again_and_ok_rows_kept(out):
    frame = pd.read_csv(out / "cells.csv")
    frame["status"], frame["error"] = "ok", ""
    frame.loc[2, ["score", "status", "error"]] = [float("nan"), "failed", "ValueError: boom, and more"]
    frame.to_csv(out / "cells.csv", index=False)
    kept = finished_rows(out, the_grid(), resume=True)
    assert len(kept) == len(frame) - 1 and all("status" not in r and "error" not in r for r in kept)


def test_resume_compares_every_field_of_the_grid_a_new_one_too(out):
    @dataclasses.dataclass(frozen=True)
    class Wider(SweepGrid):
        new_field: int = 0

    grid = the_grid()
    wider = Wider(**{f.name: getattr(grid, f.name) for f in dataclasses.fields(grid)})
    assert sweep._grid_doc(wider) == sweep._grid_doc(grid) | {"new_field": 0}
    (out / GRID).write_text(json.dumps(sweep._grid_doc(wider)))
    assert len(finished_rows(out, wider, resume=True)) == len(grid_cells(grid))
    with pytest.raises(ConfigError, match="differs from this one"):
        finished_rows(out, dataclasses.replace(wider, new_field=1), resume=True)
