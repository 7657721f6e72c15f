"""`saeda devices [--json]`: what is plugged in (known USB ids and serial ports)."""

from __future__ import annotations

import json

import typer

from saeda_collect.devices.discovery import Discovery, SerialPort, UsbDevice, discover

JSON_OPTION = typer.Option(False, "--json", help="Print a stable JSON document instead of text.")


def register(app: typer.Typer) -> None:
    """Add this group's top-level commands to the root app."""
    app.command("devices")(devices)


def devices(as_json: bool = JSON_OPTION) -> None:
    """List the rig's sensors that are plugged in: Walabot over USB, HPS-3D160 over serial."""
    found = discover()
    typer.echo(json.dumps(found.to_dict(), indent=2, sort_keys=True) if as_json else render_text(found))


def render_text(found: Discovery) -> str:
    lines = ["USB:"]
    if found.usb_error:
        lines.append(f"  {found.usb_error}")
    elif not found.usb:
        lines.append("  no known device (Walabot 2c9c:1000) found")
    lines += [f"  {_usb_line(d)}" for d in found.usb]
    lines.append("Serial ports:")
    lines += [f"  {_serial_line(p)}" for p in found.serial] or ["  none"]
    return "\n".join(lines)


def _usb_line(dev: UsbDevice) -> str:
    where = f" (bus {dev.bus}, address {dev.address})" if dev.bus is not None else ""
    return f"{dev.vid:04x}:{dev.pid:04x}  {dev.known.name}{where}  driver={dev.known.driver}"


def _serial_line(port: SerialPort) -> str:
    text = f"{port.device}  {port.description}"
    if port.vid is not None and port.pid is not None:
        text += f"  [{port.vid:04x}:{port.pid:04x}]"
    if port.hint:
        text += f"  -> {port.hint.name} (driver={port.hint.driver}; {port.hint.note})"
    return text
