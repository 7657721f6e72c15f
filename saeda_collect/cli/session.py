"""`saeda session list|info|verify|repair|import|export` (the `windows` command is mounted by cli/windows.py)."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from saeda_collect.cli.common import EXIT_ERROR, make_app, progress_bars
from saeda_collect.errors import ConfigError, SessionError
from saeda_collect.interop import needs_ros_extra
from saeda_collect.tasks import label_text

app = make_app("session commands: list, info, verify, repair, windows, import, export")


@app.command("list")
def list_cmd(directory: Path = typer.Argument(..., help="folder holding session folders")) -> None:
    """One line per session under DIRECTORY: id, status, task, label, frames per sensor."""
    from saeda_collect.session.catalog import list_sessions

    if not directory.is_dir():
        raise SessionError(f"{directory}: no such folder")
    table = Table("session", "status", "task", "label", "frames", "started")
    for row in list_sessions(directory):
        frames = ", ".join(f"{s} {n}" for s, n in row.get("frames", {}).items()) or row["error"]
        label = label_text(row["label"]) if "label" in row else ""
        table.add_row(row["session_id"], row["status"], row.get("task", ""), label, frames, row.get("started", ""))
    Console(width=200).print(table)


@app.command("info")
def info_cmd(
    path: Path = typer.Argument(..., help="session folder"), as_json: bool = typer.Option(False, "--json", help="print JSON")
) -> None:
    """What the session holds: labels, clock, per-sensor frames, rates, drops, gaps, events."""
    from saeda_collect.session.catalog import describe

    info = describe(path)
    if as_json:
        typer.echo(json.dumps(info, indent=2))
        return
    console = Console(width=200)
    console.print(f"[bold]{info['session_id']}[/]  status {info['status']}  task {info['task']}  label {label_text(info['label'])}")
    console.print(f"started {info['started']}  duration {info['duration_s']} s  operator {info['operator']}  rig {info['rig']}")
    if info["note"]:
        console.print(f"note {info['note']}", markup=False, highlight=False)
    if info["imported"] is not None:
        origin = info["imported"]
        console.print(
            f"imported from {origin['recording']} ({origin['format']}, {origin['library']}), stamps from the {origin['clock']} clock"
            + (f"; reading stopped {origin['stopped']}" if origin["stopped"] else ""),
            markup=False,
        )
    if info["simulation"] is not None:
        from saeda_collect.simulation.route import route_from_legs, route_text

        sim = info["simulation"]
        shown = (
            f"route {route_text(route_from_legs(sim['route'], info['task'], 'route'))}" if sim.get("route") else f"surface {sim['surface']}"
        )
        console.print(f"simulated {shown}  seed {sim['seed']}  (the simulator's truth, not a label)")
    table = Table(
        "sensor",
        "frames",
        "fps nominal",
        "fps measured",
        "max interval s",
        "device drops",
        "queue drops",
        "CRC errors",
        "bytes discarded",
        "gaps",
    )
    for name, s in info["sensors"].items():
        gaps = ", ".join(f"{g['start_s']:.2f}-{g['end_s']:.2f} s" for g in s["gaps"] or []) or "-"
        table.add_row(
            name,
            str(s["frames"]),
            f"{s['fps_nominal']:g}",
            str(s["fps_measured"]),
            str(s["max_interval_s"]),
            str(s["device_drops"]),
            str(s["queue_drops"]),
            str(s["crc_errors"]),
            str(s["discarded_bytes"]),
            gaps,
        )
    console.print(table)
    for s in info["sensors"].values():
        for warning in s["warnings"]:
            console.print(f"  warning: {warning}", markup=False)
    for event in info["events"]:
        console.print(f"  {event['t_s']:8.2f} s  {event['sensor']:<8} {event['kind']:<10} {event['detail']}")


@app.command("verify")
def verify_cmd(path: Path = typer.Argument(..., help="session folder")) -> None:
    """Check counts, shapes, dtypes, stamps, stats and status; exit non-zero on any problem."""
    from saeda_collect.session.verify import verify

    problems = verify(path)
    for problem in problems:
        typer.echo(f"problem: {problem}", err=True)
    if problems:
        raise typer.Exit(EXIT_ERROR)
    typer.echo(f"ok: {path}")


@app.command("repair")
def repair_cmd(path: Path = typer.Argument(..., help="session folder left in status 'recording'")) -> None:
    """Trim a killed session to its whole chunks and mark it 'repaired'; fail naming what
    verify still finds (damaged bytes, stamps, a label), which trimming cannot mend."""
    from saeda_collect.session.repair import repair
    from saeda_collect.session.verify import verify

    report = repair(path)
    for fix in report.sensors:
        typer.echo(f"{fix.sensor}: {fix.describe()}")
    left = verify(path)
    if left:
        raise SessionError("\n".join(f"{path}: repair cannot mend: {problem}" for problem in left))
    typer.echo(f"repaired: {path}" if report.repaired else f"{path}: status is {report.status_before!r}; nothing to repair")


@app.command("import")
def import_cmd(
    recording: Path = typer.Argument(..., help="a rosbag2 folder, .db3 or .mcap file, a ROS 1 .bag, or an MCAP file"),
    map_file: Path = typer.Option(..., "--map", help="import map TOML: topic per sensor, field, clock, task and label"),
    out: Path = typer.Option(..., "--out", help="folder to write the new session folder in"),
    partial: bool = typer.Option(
        False, "--partial", help="a damaged recording: import what comes before the damage instead of refusing it"
    ),
) -> None:
    """Import a recording from another rig as one new session; print what was skipped."""
    with needs_ros_extra("session import"), progress_bars() as bars:
        from saeda_collect.interop.importer import import_recording
        from saeda_collect.interop.importmap import load_map

        report = import_recording(recording, load_map(map_file), out, partial=partial, progress=bars)
    for line in report.warnings + ([f"recording cut: reading stopped {report.stopped}"] if report.stopped else []):
        typer.echo(f"warning: {line}", err=True)
    typer.echo(f"imported: {report.session} ({', '.join(f'{s} {n}' for s, n in report.frames.items())} frames)")


@app.command("export")
def export_cmd(
    path: Path = typer.Argument(..., help="session folder"),
    fmt: str = typer.Option("mcap", "--format", help="mcap (the only format)"),
    out: Path = typer.Option(..., "--out", help="the MCAP file to write; its import map goes beside it (FILE.map.toml)"),
    compression: str = typer.Option("zstd", "--compression", help="MCAP chunk compression: zstd, lz4 or none"),
) -> None:
    """Write a session as MCAP for Foxglove: frames as RawImage, window labels as events, capture stats."""
    if fmt != "mcap" or compression not in ("zstd", "lz4", "none"):
        raise ConfigError(f"--format {fmt!r} --compression {compression!r}: export writes --format mcap, compression zstd, lz4 or none")
    with needs_ros_extra("session export"), progress_bars() as bars:
        from saeda_collect.interop.exporter import export_session

        report = export_session(path, out, compression=compression, progress=bars)
    typer.echo(f"exported: {report.mcap} ({report.label_events} labelled windows) and its map {report.map}")
