"""`saeda demo`: a short simulated floor capture, then what the session holds."""

from __future__ import annotations

import tempfile
from pathlib import Path

import typer

DEMO_TASK, DEMO_LABEL, DEMO_SECONDS = "floor", "wet_tiles", 6.0


def demo(
    out: Path | None = typer.Option(None, "--out", help="folder for the demo session (default: a new temporary folder)"),
    seconds: float = typer.Option(DEMO_SECONDS, "--seconds", help="length of the simulated capture"),
) -> None:
    """Record a few seconds from the simulated rig and show where the session is and what it holds."""
    from rich.console import Console

    from saeda_collect.capture.display import summary_table
    from saeda_collect.capture.run import record, simulated_capture_rig
    from saeda_collect.session.catalog import describe
    from saeda_collect.session.verify import verify

    out = out or Path(tempfile.mkdtemp(prefix="saeda-demo-"))
    console = Console()
    console.print(f"recording {seconds:g} s of simulated {DEMO_TASK} ({DEMO_LABEL}) into {out} ...")
    result = record(simulated_capture_rig(DEMO_TASK, DEMO_LABEL), out, task=DEMO_TASK, label=DEMO_LABEL, duration_s=seconds)
    console.print(summary_table(result))
    info = describe(result.path)
    for name, s in info["sensors"].items():
        console.print(f"  {name}: {s['frames']} frames of {s['shape']} {s['dtype']} at {s['fps_measured']} fps (nominal {s['fps_nominal']:g})")
    problems = verify(result.path)
    console.print("verify: ok" if not problems else f"verify: {len(problems)} problems: {problems}")
    console.print(f"session: {result.path}")
    console.print(f"next: saeda session info {result.path}")


def register(app: typer.Typer) -> None:
    """Add `saeda demo` to the root app."""
    app.command("demo")(demo)
