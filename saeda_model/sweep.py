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

Outputs in --out: cells.csv (every fit, with macro F1 or MSE beside the score),
table.csv / table.json (mean, std over seeds), columns.csv / columns.json (the five
columns), curve.png.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from saeda_collect.dataset.reader import open_version
from saeda_collect.errors import ConfigError
from saeda_model.data import WindowDataset
from saeda_model.evaluate import headline, score
from saeda_model.run import PROTOCOLS, RunSpec, decode_splits, fit_method, method_class, new_method, run_arrays, write_json
from saeda_model.transform import ViewSpec, WindowTransform

REFERENCE_BUDGET = 5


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
        except ValueError:
            raise ConfigError(f"--budgets {budgets!r}: write whole numbers, e.g. 1,2,5,10,20 (0: every label)") from None
        pairs = tuple(tuple(p.strip() for p in d.split("->")) for d in directions.split(",") if d.strip())
        if not names or not sizes or min(sizes) < 0 or seeds < 1 or any(len(p) != 2 or p[0] == p[1] for p in pairs):
            raise ConfigError(f"sweep grid: need methods, budgets >= 0, --seeds >= 1 and directions like lidar->radar (got {directions!r})")
        if kw.get("protocol", "paper") not in PROTOCOLS:
            raise ConfigError(f"--protocol {kw['protocol']!r}: use one of {', '.join(PROTOCOLS)}")
        return cls(dataset, names, sizes, seeds, pairs, **kw)  # type: ignore[arg-type]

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
        return RunSpec(self.dataset, direction[0], direction[1], method, budget or None, seed, self.epochs, self.view,
                       self.params.get(method, {}), protocol, hidden)  # fmt: skip


@dataclass
class SweepResult:
    cells: pd.DataFrame
    table: pd.DataFrame
    columns: pd.DataFrame | None
    files: list[Path]
    seconds: float


class Sweeper:
    """Runs the cells of a grid over splits decoded once."""

    def __init__(self, grid: SweepGrid, train: WindowDataset, test: WindowDataset, kind: str, on_cell: Any = None, val: WindowDataset | None = None) -> None:
        self.grid, self.train, self.test, self.kind, self.on_cell, self.val = grid, train, test, kind, on_cell, val
        self.rows: list[dict[str, Any]] = []

    def cell(self, column: str, spec: RunSpec) -> None:
        began = time.perf_counter()
        data = run_arrays(self.train, self.test, spec, self.val)
        model = fit_method(new_method(spec, self.kind), data)
        self.record(column, spec, score(self.kind, data.y_test, model.predict(data.x_test)), began)

    def fusion_cell(self, a: str, b: str, seed: int) -> None:
        """Both sensors at inference: Fusion on the paired train windows, all labels."""
        began = time.perf_counter()
        spec = self.grid.spec((a, b), "fusion", None, seed, protocol="paper")
        rows = np.flatnonzero(self.train.labelled)
        model = new_method(spec, self.kind).fit(self.train.arrays(a, rows), self.train.labels(rows), self.train.arrays(b, rows))
        y_pred = model.predict(self.test.arrays(a), self.test.arrays(b))
        self.record(f"{a} + {b}", spec, score(self.kind, self.test.labels(), y_pred), began)

    def record(self, column: str, spec: RunSpec, metrics: dict[str, Any], began: float) -> None:
        value = headline(metrics)
        budget = spec.labelled_per_class or 0
        extra = {"mse": metrics["mse"]} if metrics["kind"] == "regression" else {"macro_f1": metrics["macro_f1"]}
        self.rows.append({"direction": column, "method": spec.method, "budget": budget, "seed": spec.seed,
                          "score": value, **extra, "seconds": round(time.perf_counter() - began, 2)})  # fmt: skip
        if self.on_cell is not None:
            self.on_cell(self.rows[-1])

    def budget_cells(self) -> None:
        g = self.grid
        for direction in g.directions:
            for method in g.methods:
                for budget in g.budgets:
                    for seed in range(g.seeds):
                        self.cell(f"{direction[0]} -> {direction[1]}", g.spec(direction, method, budget, seed))

    def column_cells(self) -> None:
        g = self.grid
        for sensor in g.sensors:
            for seed in range(g.seeds):
                self.cell(f"{sensor} alone", g.spec((sensor, sensor), "target-only", None, seed, protocol="paper"))
        if len(g.sensors) >= 2:
            for seed in range(g.seeds):
                self.fusion_cell(g.sensors[0], g.sensors[1], seed)

    def n_cells(self) -> int:
        g = self.grid
        extra = g.seeds * (len(g.sensors) + (1 if len(g.sensors) >= 2 else 0)) if g.columns else 0
        return len(g.directions) * len(g.methods) * len(g.budgets) * g.seeds + extra


def aggregate(cells: pd.DataFrame) -> pd.DataFrame:
    """Mean and std (over seeds) of the score per direction, method and budget."""
    agg = cells.groupby(["direction", "method", "budget"], sort=True)["score"].agg(["mean", "std", "count"]).reset_index()
    agg["std"] = agg["std"].fillna(0.0)
    return agg


def five_columns(table: pd.DataFrame, grid: SweepGrid) -> pd.DataFrame:
    """Rows: 'supervised (all labels)' (alone + fusion) and each method (transfer at the reference budget)."""
    a_b = [f"{s} alone" for s in sorted(grid.sensors, reverse=True)]  # the paper's order: radar first
    fusion = [f"{grid.sensors[0]} + {grid.sensors[1]}"] if len(grid.sensors) >= 2 else []
    transfers = [f"{d[0]} -> {d[1]}" for d in grid.directions]
    names = a_b + sorted(transfers, reverse=True) + fusion
    supervised = {c: _cell(table, c, "target-only", 0) for c in a_b} | {c: _cell(table, c, "fusion", 0) for c in fusion}
    rows = [{"method": "supervised (all labels)"} | supervised]
    for method in grid.methods:
        rows.append({"method": method} | {c: _cell(table, c, method, grid.reference_budget) for c in transfers})
    return pd.DataFrame(rows, columns=["method", *names]).fillna("")


def _cell(table: pd.DataFrame, direction: str, method: str, budget: int) -> str:
    hit = table[(table["direction"] == direction) & (table["method"] == method) & (table["budget"] == budget)]
    return "" if hit.empty else f"{hit['mean'].iloc[0]:.3f} ± {hit['std'].iloc[0]:.3f}"


def run_sweep(grid: SweepGrid, out: str | Path, *, console: Any = None, progress: bool = True, cache: Path | None = None) -> SweepResult:
    """Run every cell of `grid`, write the tables and the curve to `out`, print them;
    `cache`: a folder for decoded windows (see `WindowDataset`)."""
    from rich.console import Console

    from saeda_model.pictures import curve_picture

    console = console or Console()
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        raise ConfigError(f"--out {out}: already exists and is not empty; pick a new folder")
    began = time.perf_counter()
    version = open_version(grid.dataset)
    kind = version.task.kind
    for method in grid.methods:  # bad settings fail before any window is decoded
        new_method(grid.spec(grid.directions[0], method, None, 0), kind)
    transform = WindowTransform.for_version(version, grid.sensors, grid.view)
    with sweep_bars(console, enabled=progress) as (on_window, on_cell_factory):
        train, val, test = decode_splits(version, transform, on_window, cache=cache)
        sweeper = Sweeper(grid, train, test, kind, val=val)
        sweeper.on_cell = on_cell_factory(sweeper.n_cells())
        sweeper.budget_cells()
        if grid.columns:
            sweeper.column_cells()
    out.mkdir(parents=True, exist_ok=True)
    cells = pd.DataFrame(sweeper.rows)
    table = aggregate(cells)
    columns = five_columns(table, grid) if grid.columns else None
    metric = "R^2" if kind == "regression" else "accuracy"
    files = write_outputs(out, cells, table, columns, {"grid": _grid_doc(grid), "metric": metric, "version": version.version})
    curve_rows = table[table["direction"].str.contains("->")].to_dict("records")
    curve_picture(out / "curve.png", curve_rows, metric, f"{version.task.name} ({version.source}): {metric} vs labelled target windows")
    files.append(out / "curve.png")
    print_tables(console, table, columns, metric)
    return SweepResult(cells, table, columns, files, time.perf_counter() - began)


def _grid_doc(grid: SweepGrid) -> dict[str, Any]:
    return {"dataset": grid.dataset, "methods": list(grid.methods), "budgets": list(grid.budgets), "seeds": grid.seeds,
            "directions": [list(d) for d in grid.directions], "epochs": grid.epochs, "view": grid.view.to_dict(),
            "params": grid.params, "protocol": grid.protocol, "hidden_sessions": grid.hidden_sessions}  # fmt: skip


def write_outputs(out: Path, cells: pd.DataFrame, table: pd.DataFrame, columns: pd.DataFrame | None, meta: dict[str, Any]) -> list[Path]:
    cells.to_csv(out / "cells.csv", index=False)
    table.to_csv(out / "table.csv", index=False)
    write_json(out / "table.json", meta | {"rows": table.to_dict("records")})
    files = [out / "cells.csv", out / "table.csv", out / "table.json"]
    if columns is not None:
        columns.to_csv(out / "columns.csv", index=False)
        write_json(out / "columns.json", meta | {"rows": columns.to_dict("records")})
        files += [out / "columns.csv", out / "columns.json"]
    return files


@contextlib.contextmanager
def sweep_bars(console: Any, *, enabled: bool = True) -> Iterator[tuple[Any, Any]]:
    """(per-window callback, factory of the per-cell callback) drawing rich bars."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, console=console, disable=not enabled) as bars:
        tasks: dict[str, Any] = {}

        def on_window(split: str, done: int, total: int) -> None:
            if split not in tasks:
                tasks[split] = bars.add_task(f"decode {split} windows", total=total)
            bars.update(tasks[split], completed=done)

        def on_cell_factory(total: int) -> Any:
            task = bars.add_task("fits", total=total)

            def on_cell(row: dict[str, Any]) -> None:
                bars.update(task, advance=1, description=f"{row['direction']} {row['method']} k={row['budget']} seed {row['seed']}: {row['score']:.3f}")

            return on_cell

        yield on_window, on_cell_factory


def print_tables(console: Any, table: pd.DataFrame, columns: pd.DataFrame | None, metric: str) -> None:
    """The budget table (mean ± std over seeds) and the five columns, with rich."""
    from rich.table import Table

    budgets = table[table["direction"].str.contains("->")]
    t = Table(title=f"{metric}: mean ± std over seeds, by labelled target windows per class")
    sizes = sorted(budgets["budget"].unique())
    for name in ("direction", "method", *map(str, sizes)):
        t.add_column(name)
    for (direction, method), group in budgets.groupby(["direction", "method"], sort=True):
        cells = {int(r.budget): f"{r.mean:.3f} ± {r.std:.3f}" for r in group.itertuples()}
        t.add_row(direction, method, *(cells.get(int(b), "") for b in sizes))
    console.print(t)
    if columns is not None:
        c = Table(title=f"{metric}: the paper's five columns")
        for name in columns.columns:
            c.add_column(name)
        for row in columns.itertuples(index=False):
            c.add_row(*map(str, row))
        console.print(c)
