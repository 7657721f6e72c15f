"""`saeda sweep`: the paper's label-budget question, and its five-column table.

Every (direction, method, budget, seed) cell trains one method on windows decoded
once per sweep and scores it on the test split (accuracy, or R^2 for regression).
The five columns of the paper's tables, for any dataset version:

- "<sensor> alone": TargetOnly on that sensor with ALL train-split labels;
- "<a> -> <b>": each method's transfer at the reference budget (5 per class, or the
  nearest budget in the grid);
- "<a> + <b>": both sensors at inference: the Fusion method (an encoder per sensor,
  concatenated bottlenecks, one head) on paired windows with all labels: the upper
  bound transfer tries to approach.

Outputs in --out: grid.json (the grid, for --resume), cells.csv (every fit, with
macro F1 or MSE beside the score, rewritten as each fit finishes; a failed fit is a
row with status "failed" and its error), table.csv / table.json (mean, std over
seeds), columns.csv / columns.json (the five columns), curve.png.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from saeda_collect.dataset.reader import DatasetVersion
from saeda_collect.errors import ConfigError
from saeda_collect.outputs import written_whole
from saeda_collect.progress import SILENT, Progress
from saeda_model.data import WindowDataset
from saeda_model.metrics import headline, score
from saeda_model.preflight import check_pairs, open_release
from saeda_model.run import decode_splits, fit_method, new_method, run_arrays, write_json
from saeda_model.run_config import RunSpec, method_class
from saeda_model.sweep_resume import resumed_rows
from saeda_model.transform import ViewSpec, WindowTransform

REFERENCE_BUDGET = 5
GRID, CELLS = "grid.json", "cells.csv"
KEYS = ["direction", "method", "budget"]
# The methods of the supervised columns: "<sensor> alone" and "<a> + <b>" (both sensors at inference)
ALONE, BOTH = "target-only", "fusion"
CELL_COLUMNS = ("direction", "method", "budget", "seed", "score", "macro_f1", "mse", "seconds", "status", "error")


@dataclass(frozen=True)
class SweepGrid:
    dataset: str
    methods: tuple[str, ...]
    budgets: tuple[int, ...]
    seeds: int
    directions: tuple[tuple[str, str], ...]
    columns: bool = True
    epochs: int | None = None
    view: ViewSpec = ViewSpec()
    params: dict[str, dict[str, Any]] = field(default_factory=dict)  # method -> extra settings
    protocol: str = "paper"
    hidden_sessions: int = 0

    @classmethod
    def parse(cls, dataset: str, methods: str, budgets: str, seeds: int, directions: str, **kw: Any) -> SweepGrid:
        names = tuple(m.strip() for m in methods.split(",") if m.strip())
        for name in names:
            method_class(name)  # unknown or missing methods fail before hours of training
        for name in kw.get("params", {}):
            if name not in names:
                raise ConfigError(f"--param {name}.*: method {name!r} is not in this sweep (--methods {','.join(names)})")
        try:
            sizes = tuple(sorted({int(b) for b in budgets.split(",") if b.strip()}))
        except ValueError as err:
            raise ConfigError(f"--budgets {budgets!r}: write whole numbers, e.g. 1,2,5,10,20 (0: every label)") from err
        pairs = tuple(tuple(p.strip() for p in d.split("->")) for d in directions.split(",") if d.strip())
        if not names or not sizes or min(sizes) < 0 or seeds < 1 or any(len(p) != 2 or p[0] == p[1] for p in pairs):
            raise ConfigError(f"sweep grid: need methods, budgets >= 0, --seeds >= 1 and directions like lidar->radar (got {directions!r})")
        grid = cls(dataset, names, sizes, seeds, pairs, **kw)  # type: ignore[arg-type]
        grid.spec(pairs[0], names[0], None, 0)  # RunSpec's own checks (--protocol, --hide-sessions), now
        return grid

    @property
    def sensors(self) -> list[str]:
        return sorted({s for pair in self.directions for s in pair})

    @property
    def reference_budget(self) -> int:
        return min(self.budgets, key=lambda b: (abs(b - REFERENCE_BUDGET), b))

    def spec(self, direction: tuple[str, str], method: str, budget: int | None, seed: int, *, protocol: str | None = None) -> RunSpec:
        """One cell's run; budget 0 or None: every label. The supervised columns use the paper protocol."""
        protocol = protocol or self.protocol
        hidden = self.hidden_sessions if protocol == "rig" else 0
        return RunSpec(
            dataset=self.dataset,
            source=direction[0],
            target=direction[1],
            method=method,
            labelled_per_class=budget or None,
            seed=seed,
            epochs=self.epochs,
            view=self.view,
            params=self.params.get(method, {}),
            protocol=protocol,
            hidden_sessions=hidden,
        )


@dataclass
class SweepResult:
    cells: pd.DataFrame
    table: pd.DataFrame
    columns: pd.DataFrame | None
    files: list[Path]
    seconds: float
    metric: str  # "accuracy", or "R^2" for regression


@dataclass(frozen=True)
class Cell:
    """One fit of a sweep: its table column ("lidar -> radar", "radar alone", "lidar + radar") and run."""

    column: str
    spec: RunSpec

    @property
    def key(self) -> tuple[str, str, int, int]:
        """(direction, method, budget, seed): the cell's row in cells.csv."""
        return self.column, self.spec.method, self.spec.labelled_per_class or 0, self.spec.seed


def grid_cells(grid: SweepGrid) -> list[Cell]:
    """Every cell of `grid`, in table order: the budget cells, then the five columns' cells."""
    g = grid
    cells = [
        Cell(f"{d[0]} -> {d[1]}", g.spec(d, m, b, seed))
        for d in g.directions
        for m in g.methods
        for b in g.budgets
        for seed in range(g.seeds)
    ]
    if not g.columns:
        return cells
    cells += [Cell(f"{s} alone", g.spec((s, s), ALONE, None, seed, protocol="paper")) for s in g.sensors for seed in range(g.seeds)]
    if len(g.sensors) >= 2:
        a, b = g.sensors[:2]
        cells += [Cell(f"{a} + {b}", g.spec((a, b), BOTH, None, seed, protocol="paper")) for seed in range(g.seeds)]
    return cells


@dataclass(frozen=True)
class Splits:
    """The decoded windows every cell of a sweep fits on, and the problem ("classification" | "regression")."""

    train: WindowDataset
    val: WindowDataset | None
    test: WindowDataset
    problem: str


def decode_sweep(version: DatasetVersion, sensors: list[str], view: ViewSpec, on_window: Any = None, cache: Path | None = None) -> Splits:
    transform = WindowTransform.for_version(version, sensors, view)
    train, val, test = decode_splits(version, transform, on_window, cache=cache)
    return Splits(train, val, test, version.task.kind)


def fit_cell(splits: Splits, cell: Cell) -> dict[str, Any]:
    """Fit and score one cell: its cells.csv row."""
    began = time.perf_counter()
    spec, s = cell.spec, splits
    if method_class(spec.method).fuses_sensors:  # both sensors at inference: on the paired train windows, all labels
        a, b, rows = spec.source, spec.target, np.flatnonzero(s.train.labelled)
        model = new_method(spec, s.problem).fit(s.train.arrays(a, rows), s.train.labels(rows), s.train.arrays(b, rows))
        metrics = score(s.problem, s.test.labels(), model.predict(s.test.arrays(a), s.test.arrays(b)))
    else:
        data = run_arrays(s.train, s.test, spec, s.val)
        model = fit_method(new_method(spec, s.problem), data)
        metrics = score(s.problem, data.y_test, model.predict(data.x_test))
    extra = {"mse": metrics["mse"]} if metrics["kind"] == "regression" else {"macro_f1": metrics["macro_f1"]}
    return _row(cell) | {"score": headline(metrics), **extra, "seconds": round(time.perf_counter() - began, 2)}


def failed_row(cell: Cell, error: str) -> dict[str, Any]:
    """The cells.csv row of a fit that failed (after its retry): no score, the error's one line."""
    return _row(cell) | {"score": float("nan"), "status": "failed", "error": error}


def _row(cell: Cell) -> dict[str, Any]:
    return dict(zip(("direction", "method", "budget", "seed"), cell.key, strict=True))


def cells_frame(rows: list[dict[str, Any]], grid: SweepGrid) -> pd.DataFrame:
    """cells.csv in table order, whatever order the fits finished in; "status" and
    "error" only where a fit failed (else the columns of an in-process sweep)."""
    order = {c.key: i for i, c in enumerate(grid_cells(grid))}
    frame = pd.DataFrame(sorted(rows, key=lambda r: order[_key(r)]))
    if "status" in frame:
        frame = frame.fillna({"status": "ok", "error": ""})
    return frame[[c for c in CELL_COLUMNS if c in frame]]


def _key(row: dict[str, Any]) -> tuple[str, str, int, int]:
    return row["direction"], row["method"], int(row["budget"]), int(row["seed"])


class CellLog:
    """The sweep folder's cells.csv, rewritten whole (temp file + rename) after each
    finished fit: a killed sweep keeps its finished cells for --resume. The folder and
    its grid.json appear with the first finished fit."""

    def __init__(self, out: Path, grid: SweepGrid, rows: list[dict[str, Any]]) -> None:
        self.out, self.grid, self.rows = out, grid, rows

    def add(self, row: dict[str, Any]) -> None:
        self.rows.append(row)
        self.out.mkdir(parents=True, exist_ok=True)
        if not (self.out / GRID).exists():
            write_json(self.out / GRID, _grid_doc(self.grid))
        with written_whole(self.out / CELLS) as tmp:
            cells_frame(self.rows, self.grid).to_csv(tmp, index=False)


def finished_rows(out: Path, grid: SweepGrid, resume: bool) -> list[dict[str, Any]]:
    """The rows --resume keeps (its fits are skipped; failed ones are fitted again);
    a used --out without --resume, or with another grid, is refused."""
    if not out.exists() or not any(out.iterdir()):
        return []
    if not resume:
        raise ConfigError(f"--out {out}: already exists and is not empty; pick a new folder (or --resume a sweep there)")
    try:
        saved = json.loads((out / GRID).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ConfigError(f"--out {out}: no readable {GRID} to resume from ({e})") from e
    if saved != _grid_doc(grid):
        raise ConfigError(f"--resume {out}: that sweep's grid ({out / GRID}) differs from this one; use the same options or a new --out")
    if not (out / CELLS).exists():
        return []
    return resumed_rows(out / CELLS, {c.key for c in grid_cells(grid)})


def aggregate(cells: pd.DataFrame) -> pd.DataFrame:
    """Mean and std (over seeds) of the score per direction, method and budget; where a
    fit failed, "count" is the seeds that fitted and "failed" those that did not."""
    agg = cells.groupby(KEYS, sort=True)["score"].agg(["mean", "std", "count"]).reset_index()
    agg["std"] = agg["std"].fillna(0.0)
    if "status" in cells:
        agg["failed"] = cells["status"].eq("failed").groupby([cells[k] for k in KEYS], sort=True).sum().to_numpy()
    return agg


def five_columns(table: pd.DataFrame, grid: SweepGrid) -> pd.DataFrame:
    """Rows: 'supervised (all labels)' (alone + fusion) and each method (transfer at the reference budget)."""
    a_b = [f"{s} alone" for s in sorted(grid.sensors, reverse=True)]  # the paper's order: radar first
    fusion = [f"{grid.sensors[0]} + {grid.sensors[1]}"] if len(grid.sensors) >= 2 else []
    transfers = [f"{d[0]} -> {d[1]}" for d in grid.directions]
    names = a_b + sorted(transfers, reverse=True) + fusion
    supervised = {c: _cell(table, c, ALONE, 0) for c in a_b} | {c: _cell(table, c, BOTH, 0) for c in fusion}
    rows = [{"method": "supervised (all labels)"} | supervised]
    for method in grid.methods:
        rows.append({"method": method} | {c: _cell(table, c, method, grid.reference_budget) for c in transfers})
    return pd.DataFrame(rows, columns=["method", *names]).fillna("")


def _cell(table: pd.DataFrame, direction: str, method: str, budget: int) -> str:
    hit = table[(table["direction"] == direction) & (table["method"] == method) & (table["budget"] == budget)]
    return "" if hit.empty else mean_std(hit.iloc[0])


def mean_std(row: Any) -> str:
    """ "0.812 ± 0.031", marked where seeds failed: "0.812 ± 0.031 (1 failed)"."""
    failed = int(row.get("failed", 0))
    return f"{row['mean']:.3f} ± {row['std']:.3f}" + (f" ({failed} failed)" if failed else "")


# fit_cells(grid, cells, on_row, cache): fit every cell, calling on_row(row) as each finishes
FitCells = Callable[[SweepGrid, list[Cell], Callable[[dict[str, Any]], None], Path | None], None]


def run_sweep(
    grid: SweepGrid,
    out: str | Path,
    *,
    progress: Progress = SILENT,
    cache: Path | None = None,
    fit_cells: FitCells | None = None,
    resume: bool = False,
    on_line: Callable[[str], None] | None = None,
) -> SweepResult:
    """Run every cell of `grid` and write the tables and the curve to `out`; `cache`: a
    folder for decoded windows (see `WindowDataset`). The fits run in this process, or
    through `fit_cells` (a dask cluster: saeda_model/cluster.py); `resume`: skip the cells
    `out`'s cells.csv already holds; `on_line`: told a line per finished fit (a log for
    where no progress bar shows)."""
    from saeda_model.pictures import curve_picture

    out = Path(out)
    log = CellLog(out, grid, finished_rows(out, grid, resume))
    began = time.perf_counter()
    version = open_release(grid.dataset)
    problem = version.task.kind
    metric = "R^2" if problem == "regression" else "accuracy"
    for method in grid.methods:  # bad settings fail before any window is decoded
        new_method(grid.spec(grid.directions[0], method, None, 0), problem)
    check_pairs(version, grid.spec(grid.directions[0], grid.methods[0], None, 0))
    done = {_key(r) for r in log.rows}
    todo = [c for c in grid_cells(grid) if c.key not in done]
    advance = progress.task("fits", len(todo))

    def finished(row: dict[str, Any]) -> None:
        log.add(row)
        advance(1)
        if on_line is not None:
            on_line(f"fit {len(log.rows) - len(done)} of {len(todo)}: {fit_line(row, metric)}")

    if todo and fit_cells is not None:
        fit_cells(grid, todo, finished, cache)
    elif todo:
        splits = decode_sweep(version, grid.sensors, grid.view, window_progress(progress), cache)
        for cell in todo:
            finished(fit_cell(splits, cell))
    cells = cells_frame(log.rows, grid)
    table = aggregate(cells)
    columns = five_columns(table, grid) if grid.columns else None
    files = write_outputs(out, table, columns, {"grid": _grid_doc(grid), "metric": metric, "version": version.version})
    curve_rows = table[table["direction"].str.contains("->")].to_dict("records")
    curve_picture(out / "curve.png", curve_rows, metric, f"{version.task.name} ({version.address}): {metric} vs labelled target windows")
    files.append(out / "curve.png")
    return SweepResult(cells, table, columns, files, time.perf_counter() - began, metric)


def fit_line(row: dict[str, Any], metric: str) -> str:
    """'lidar -> radar target-only k=1 seed 0: accuracy 0.812 (3.4 s)', or the fit's error."""
    cell = f"{row['direction']} {row['method']} k={row['budget']} seed {row['seed']}"
    if row.get("status") == "failed":
        return f"{cell}: failed: {row['error']}"
    return f"{cell}: {metric} {row['score']:.3f} ({row['seconds']:.1f} s)"


def window_progress(progress: Progress) -> Callable[[str, int, int], None]:
    """decode_splits' (split, done, total) reports as a task per split."""
    advances: dict[str, Any] = {}
    done_so_far: dict[str, int] = {}

    def on_window(split: str, done: int, total: int) -> None:
        if split not in advances:
            advances[split], done_so_far[split] = progress.task(f"decode {split} windows", total), 0
        advances[split](done - done_so_far[split])
        done_so_far[split] = done

    return on_window


def _grid_doc(grid: SweepGrid) -> dict[str, Any]:
    """grid.json: every field of the grid, as JSON reads it back (so --resume compares a
    new field too)."""
    doc: dict[str, Any] = json.loads(json.dumps(asdict(grid) | {"view": grid.view.to_dict()}))
    return doc


def write_outputs(out: Path, table: pd.DataFrame, columns: pd.DataFrame | None, meta: dict[str, Any]) -> list[Path]:
    table.to_csv(out / "table.csv", index=False)
    write_json(out / "table.json", meta | {"rows": table.to_dict("records")})
    files = [out / GRID, out / CELLS, out / "table.csv", out / "table.json"]
    if columns is not None:
        columns.to_csv(out / "columns.csv", index=False)
        write_json(out / "columns.json", meta | {"rows": columns.to_dict("records")})
        files += [out / "columns.csv", out / "columns.json"]
    return files
