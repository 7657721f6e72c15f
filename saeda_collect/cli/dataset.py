"""`saeda dataset init|add|tag|list|info|diff|verify|pack|export|import`.

TARGET is "PATH@VERSION" (a released tag), "PATH" (main's head) or a .zarr.zip pack;
a dataset PATH may be a folder or s3://BUCKET/PREFIX (AWS_* environment variables).
"""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from saeda_collect.cli.common import make_app, progress_bars
from saeda_collect.errors import DatasetError
from saeda_collect.tasks import label_text
from saeda_collect.windows import DEFAULT_LENGTH_S, DEFAULT_MIN_COVERAGE, DEFAULT_STRIDE_S, WindowParams

app = make_app("dataset commands: init, add, tag, list, info, diff, verify, pack, export, import")
TARGET = typer.Argument(..., help="PATH@VERSION, PATH (main's head) or a .zarr.zip pack; PATH: a folder or s3://BUCKET/PREFIX")
DATASET = typer.Argument(..., help="dataset repository: a folder or s3://BUCKET/PREFIX")
JSON = typer.Option(False, "--json", help="print JSON")


def _console() -> Console:
    return Console(width=200)


@app.command("init")
def init_cmd(
    path: str = typer.Argument(..., help="new dataset repository: a folder or s3://BUCKET/PREFIX"),
    task: str = typer.Option(..., "--task", help="floor, sandpaper or activity"),
    length: float = typer.Option(DEFAULT_LENGTH_S, "--length", help="window length, seconds"),
    stride: float = typer.Option(DEFAULT_STRIDE_S, "--stride", help="window stride, seconds"),
    min_coverage: float = typer.Option(DEFAULT_MIN_COVERAGE, "--min-coverage", help="coverage below which a window is low quality"),
    seed: int = typer.Option(0, "--seed", help="seed of the split assignment"),
) -> None:
    """Create an empty dataset for TASK."""
    from saeda_collect.dataset import SplitParams, init_dataset

    init_dataset(path, task, window_params=WindowParams(length, stride, min_coverage), split_params=SplitParams(seed=seed))
    typer.echo(f"created dataset {path} for task {task}")


@app.command("add")
def add_cmd(path: str = DATASET, sessions: list[Path] = typer.Argument(..., help="session folders")) -> None:
    """Copy sessions in (one commit); a session already there is skipped."""
    from saeda_collect.dataset import add_sessions

    with progress_bars() as progress:
        report = add_sessions(path, sessions, progress=progress)
    for sid in report.added:
        typer.echo(f"added {sid}")
    for sid in report.skipped:
        typer.echo(f"skipped {sid} (already in the dataset, same content)")
    _say_dropped(path)


@app.command("tag")
def tag_cmd(
    path: str = DATASET,
    version: str = typer.Argument(..., help="new version, MAJOR.MINOR.PATCH"),
    message: str = typer.Option(..., "--message", "-m", help="what this version is"),
) -> None:
    """Release main's head as VERSION (with splits and train statistics); a tag is never rewritten."""
    from saeda_collect.dataset import tag_version

    with progress_bars() as progress:
        snapshot = tag_version(path, version, message, progress=progress)
    typer.echo(f"tagged {path}@{version} (snapshot {snapshot})")
    _say_dropped(f"{path}@{version}")


def _say_dropped(target: str) -> None:
    from saeda_collect.dataset import open_version
    from saeda_collect.dataset.dropped import dropped_windows

    typer.echo(dropped_windows(open_version(target)).line())


@app.command("list")
def list_cmd(path: str = DATASET, as_json: bool = JSON) -> None:
    """Released versions with their messages, dates and window counts."""
    from dataclasses import asdict

    from saeda_collect.dataset import list_versions

    versions = list_versions(path)
    if as_json:
        typer.echo(json.dumps([asdict(v) for v in versions], indent=2))
        return
    table = Table("version", "released", "message", "sessions", "train", "val", "test", "dropped")
    for v in versions:
        table.add_row(
            v.version,
            v.at,
            v.message,
            str(v.n_sessions),
            *(str(v.windows.get(s, 0)) for s in ("train", "val", "test")),
            str(v.dropped_windows),
        )
    _console().print(table)


def _class_table(title: str, counts: dict[str, dict[str, int]]) -> Table:
    table = Table("class", "train", "val", "test", title=title)
    for label, row in sorted(counts.items()):
        table.add_row(label, *(str(row.get(s, 0)) for s in ("train", "val", "test")))
    return table


@app.command("info")
def info_cmd(target: str = TARGET, as_json: bool = JSON) -> None:
    """Sessions, windows per class and split, split modes and statistics of a version."""
    from saeda_collect.dataset import open_version
    from saeda_collect.dataset.diff import describe

    info = describe(open_version(target))
    if as_json:
        typer.echo(json.dumps(info, indent=2))
        return
    console = _console()
    release = info["release"] or {"version": "(main head)", "message": ""}
    console.print(f"[bold]{target}[/]  task {info['task']}  version {release['version']}  {release['message']}")
    sessions = Table("session", "label", "windows", "content hash")
    for sid, s in info["sessions"].items():
        sessions.add_row(sid, label_text(s["label"]), str(s["windows"]), s["content_hash"][:19])
    console.print(sessions)
    console.print(_class_table("windows per class and split", info["windows_per_class"]))
    console.print(
        f"{info['unlabelled_windows']} unlabelled window(s): train-split pairs only, no label; "
        f"{info['mixed_windows']} of them across a change of label (label policy: {info['label_policy']})"
    )
    splits = info["splits"]
    console.print(f"split modes {splits['modes']}; {splits['dropped_windows']} window(s) dropped at block boundaries")
    stats = Table("modality", "frames", "pixels", "invalid", "mean", "std", "min", "max", "q01", "q50", "q99", title="train statistics")
    for kind, s in info["stats"].items():
        stats.add_row(
            kind,
            *(
                f"{s.get(k, float('nan')):.6g}"
                for k in ("n_frames", "n_pixels", "n_invalid", "mean", "std", "min", "max", "q01", "q50", "q99")
            ),
        )
    console.print(stats if info["stats"] else "no statistics yet (they are computed by `saeda dataset tag`)")


@app.command("diff")
def diff_cmd(a: str = TARGET, b: str = TARGET) -> None:
    """Sessions added and removed, label changes, and windows per class and split, from A to B."""
    from saeda_collect.dataset import open_version
    from saeda_collect.dataset.diff import diff_versions
    from saeda_collect.dataset.dropped import dropped_windows

    d = diff_versions(open_version(a), open_version(b))
    console = _console()
    console.print(f"sessions added: {', '.join(d.added) or '-'}")
    console.print(f"sessions removed: {', '.join(d.removed) or '-'}")
    console.print(f"label changes: {len(d.label_changes)}")
    for c in d.label_changes:
        console.print(f"  {c.session_id} window {c.window}: {label_text(c.old)} -> {label_text(c.new)} by {c.annotator} at {c.at} {c.note}")
    console.print(_class_table(f"windows in {a}", d.windows_before.to_dict(orient="index")))
    console.print(_class_table(f"windows in {b}", d.windows_after.to_dict(orient="index")))
    for target in (a, b):
        console.print(f"{target}: {dropped_windows(open_version(target)).line()}")


@app.command("verify")
def verify_cmd(target: str = TARGET) -> None:
    """Recompute the sha256 of every array chunk and compare with the hashes written with the version."""
    from saeda_collect.dataset.integrity import verify_root
    from saeda_collect.dataset.reader import open_root_of

    problems = verify_root(open_root_of(target)[0], target)  # a pack's open checks its .sha256 first
    for problem in problems:
        typer.echo(str(problem))
    if problems:
        raise DatasetError(f"{target}: {len(problems)} chunk(s) failed verification (listed above)")
    typer.echo(f"{target}: every chunk matches its sha256")


@app.command("pack")
def pack_cmd(target: str = TARGET, out: Path = typer.Option(..., "--out", "-o", help="pack file, *.zarr.zip")) -> None:
    """Write a plain Zarr v3 zip of one version plus its .sha256."""
    from saeda_collect.dataset.pack import pack_version

    with progress_bars() as progress:
        sha = pack_version(target, out, progress=progress)
    typer.echo(f"wrote {out} and {sha}")


@app.command("export")
def export_cmd(
    target: str = TARGET,
    fmt: str = typer.Option("hdf5", "--format", help="hdf5 (the only format)"),
    out: Path = typer.Option(..., "--out", "-o", help="output file"),
) -> None:
    """Export one version to HDF5 (h5py)."""
    from saeda_collect.dataset.hdf5 import export_hdf5

    if fmt != "hdf5":
        raise DatasetError(f"--format {fmt!r}: only hdf5 is supported")
    with progress_bars() as progress:
        export_hdf5(target, out, progress=progress)
    typer.echo(f"wrote {out}")


@app.command("import")
def import_cmd(
    source: Path = typer.Argument(..., help="HDF5 file written by `saeda dataset export`"),
    path: str = typer.Argument(..., help="new dataset repository: a folder or s3://BUCKET/PREFIX"),
) -> None:
    """Create a dataset from an HDF5 export (tagged with the version it came from)."""
    from saeda_collect.dataset.hdf5 import import_hdf5

    with progress_bars() as progress:
        version = import_hdf5(source, path, progress=progress)
    typer.echo(f"imported {source} into {path}" + (f"@{version}" if version else ""))
