"""What lab staff watch while a capture runs, and the summary printed at its end.

`LiveDisplay` is a rich.live table refreshed from the recorder's `on_update`:
per sensor frames/s, frames, device and queue drops, CRC errors and link state,
with the elapsed time and MB written. It is only used on a terminal.
"""

from __future__ import annotations

from types import TracebackType

from rich.console import Console
from rich.live import Live
from rich.table import Table

from saeda_collect.capture.recorder import CaptureResult, LiveStatus

MB = 1e6


def live_table(status: LiveStatus) -> Table:
    planned = f" / {status.duration_s:g} s" if status.duration_s is not None else ""
    table = Table(title=f"recording  {status.elapsed_s:6.1f} s{planned}   {status.bytes_written / MB:8.1f} MB written (raw)")
    for column in ("sensor", "frames/s", "frames", "device drops", "queue drops", "CRC errors", "link"):
        table.add_column(column, justify="left" if column in ("sensor", "link") else "right")
    for name, s in status.sensors.items():
        link = "[green]up[/]" if s.connected else "[red]down, reconnecting[/]"
        drops = s.device_drops + s.queue_drops
        style = "yellow" if drops or s.crc_errors else ""
        table.add_row(name, f"{s.fps:.1f}", str(s.frames), str(s.device_drops), str(s.queue_drops), str(s.crc_errors), link, style=style)
    return table


class LiveDisplay:
    """Context manager; pass `update` as the recorder's `on_update`."""

    def __init__(self, console: Console) -> None:
        self._live = Live(console=console, auto_refresh=False, transient=False)

    def __enter__(self) -> LiveDisplay:
        self._live.__enter__()
        return self

    def __exit__(self, kind: type[BaseException] | None, err: BaseException | None, tb: TracebackType | None) -> None:
        self._live.__exit__(kind, err, tb)

    def update(self, status: LiveStatus) -> None:
        self._live.update(live_table(status), refresh=True)


def summary_table(result: CaptureResult) -> Table:
    table = Table(title=f"captured {result.elapsed_s:.1f} s, stopped: {result.stop_reason}")
    for column in ("sensor", "frames", "device drops", "queue drops", "CRC errors", "gaps"):
        table.add_column(column, justify="left" if column == "sensor" else "right")
    for name, s in result.stats.items():
        gaps = ", ".join(f"{g.start_s:.1f}-{g.end_s:.1f} s" for g in s.gaps) or "-"
        table.add_row(name, str(s.frames), str(s.device_drops), str(s.queue_drops), str(s.crc_errors), gaps)
    return table
