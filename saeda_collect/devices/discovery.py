"""What is plugged in: known USB ids (pyusb) and serial ports (pyserial).

pyusb only enumerates descriptors here; it never claims an interface, because
the Walabot SDK opens its device itself through libusb. The HPS-3D160's USB id
is unknown, so every `/dev/ttyACM*` port is reported as a possible HPS-3D160.
"""

from __future__ import annotations

import fnmatch
from dataclasses import asdict, dataclass, field
from typing import Any

DISCOVERY_SCHEMA = "saeda.devices"
DISCOVERY_VERSION = 1


@dataclass(frozen=True)
class KnownDevice:
    name: str
    driver: str
    note: str = ""


# (vendor id, product id) -> what it is. One source for the Walabot id: the SDK's udev rule.
KNOWN_USB: dict[tuple[int, int], KnownDevice] = {
    (0x2C9C, 0x1000): KnownDevice("Vayyar Walabot", "walabot", "opened by the Walabot SDK (libusb)"),
}
HPS3D_PORT_PATTERN = "/dev/ttyACM*"
HPS3D_HINT = KnownDevice("possible Hypersen HPS-3D160", "hps3d", "its USB id is unknown; any CDC-ACM port may be it")
NO_BACKEND = "no libusb backend for pyusb: install libusb-1.0 (e.g. apt install libusb-1.0-0) to list USB devices"


@dataclass(frozen=True)
class UsbDevice:
    vid: int
    pid: int
    bus: int | None
    address: int | None
    known: KnownDevice

    def to_dict(self) -> dict[str, Any]:
        return {"id": f"{self.vid:04x}:{self.pid:04x}", "bus": self.bus, "address": self.address, **asdict(self.known)}


@dataclass(frozen=True)
class SerialPort:
    device: str
    description: str
    vid: int | None
    pid: int | None
    serial_number: str | None
    hint: KnownDevice | None

    def to_dict(self) -> dict[str, Any]:
        usb_id = f"{self.vid:04x}:{self.pid:04x}" if self.vid is not None and self.pid is not None else None
        return {
            "device": self.device,
            "description": self.description,
            "usb_id": usb_id,
            "serial_number": self.serial_number,
            "hint": asdict(self.hint) if self.hint else None,
        }


@dataclass(frozen=True)
class Discovery:
    usb: list[UsbDevice] = field(default_factory=list)
    usb_error: str | None = None  # why USB could not be listed (no backend), else None
    serial: list[SerialPort] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """A stable document: fixed keys, devices sorted."""
        return {
            "schema": DISCOVERY_SCHEMA,
            "version": DISCOVERY_VERSION,
            "usb": {"available": self.usb_error is None, "error": self.usb_error, "devices": [d.to_dict() for d in self.usb]},
            "serial": [p.to_dict() for p in self.serial],
        }


def list_usb() -> tuple[list[UsbDevice], str | None]:
    """USB devices whose id is in KNOWN_USB, and the reason if USB cannot be listed."""
    try:
        import usb.core  # pyusb: imported here so `saeda` starts without touching libusb
    except ImportError:
        return [], "pyusb is not installed: pip install pyusb to list USB devices"
    try:
        found = [
            UsbDevice(dev.idVendor, dev.idProduct, getattr(dev, "bus", None), getattr(dev, "address", None), KNOWN_USB[key])
            for dev in usb.core.find(find_all=True)
            if (key := (dev.idVendor, dev.idProduct)) in KNOWN_USB
        ]
    except usb.core.NoBackendError:
        return [], NO_BACKEND
    return sorted(found, key=lambda d: (d.vid, d.pid, d.bus or 0, d.address or 0)), None


def list_serial() -> list[SerialPort]:
    """Every serial port pyserial sees, with a hint where it may be one of the rig's sensors."""
    from serial.tools import list_ports

    ports = [
        SerialPort(
            device=p.device,
            description=p.description or "",
            vid=p.vid,
            pid=p.pid,
            serial_number=p.serial_number,
            hint=_serial_hint(p.device, p.vid, p.pid),
        )
        for p in list_ports.comports()
    ]
    return sorted(ports, key=lambda p: p.device)


def _serial_hint(device: str, vid: int | None, pid: int | None) -> KnownDevice | None:
    if vid is not None and pid is not None and (vid, pid) in KNOWN_USB:
        return KNOWN_USB[(vid, pid)]
    return HPS3D_HINT if fnmatch.fnmatch(device, HPS3D_PORT_PATTERN) else None


def discover() -> Discovery:
    """Everything `saeda devices` reports."""
    usb_devices, usb_error = list_usb()
    return Discovery(usb=usb_devices, usb_error=usb_error, serial=list_serial())
