"""`saeda devices` over monkeypatched pyusb and pyserial."""

from __future__ import annotations

import json
from types import SimpleNamespace

import pytest
import serial.tools.list_ports as list_ports
import usb.core
from typer.testing import CliRunner

from saeda_collect.cli.main import app
from saeda_collect.devices.discovery import discover

WALABOT = SimpleNamespace(idVendor=0x2C9C, idProduct=0x1000, bus=1, address=7)
KEYBOARD = SimpleNamespace(idVendor=0x046D, idProduct=0xC31C, bus=1, address=2)
ACM = SimpleNamespace(device="/dev/ttyACM0", description="USB CDC", vid=0x0483, pid=0x5740, serial_number="A1")
UART = SimpleNamespace(device="/dev/ttyS0", description="ttyS0", vid=None, pid=None, serial_number=None)


@pytest.fixture
def backend(monkeypatch):
    found = [KEYBOARD, WALABOT]
    monkeypatch.setattr(usb.core, "find", lambda find_all=False, **kw: iter(found))
    monkeypatch.setattr(list_ports, "comports", lambda *a, **kw: [UART, ACM])


@pytest.fixture
def no_backend(monkeypatch):
    def find(**kw):
        raise usb.core.NoBackendError("No backend available")

    monkeypatch.setattr(usb.core, "find", find)
    monkeypatch.setattr(list_ports, "comports", lambda *a, **kw: [ACM])


def run(*args: str):
    return CliRunner().invoke(app, ["devices", *args])


def test_text_lists_known_usb_and_serial(backend):
    result = run()
    assert result.exit_code == 0, result.output
    assert "2c9c:1000  Vayyar Walabot (bus 1, address 7)  driver=walabot" in result.output
    assert "046d" not in result.output  # unknown USB ids are not listed
    acm = next(line for line in result.output.splitlines() if "/dev/ttyACM0" in line)
    assert "possible Hypersen HPS-3D160" in acm and "[0483:5740]" in acm
    ttys = next(line for line in result.output.splitlines() if "/dev/ttyS0" in line)
    assert "HPS" not in ttys


def test_json_is_stable_and_complete(backend):
    first, second = run("--json"), run("--json")
    assert first.exit_code == 0 and first.output == second.output
    doc = json.loads(first.output)
    assert doc["schema"] == "saeda.devices" and doc["version"] == 1
    assert doc["usb"] == {
        "available": True,
        "error": None,
        "devices": [
            {
                "id": "2c9c:1000",
                "bus": 1,
                "address": 7,
                "name": "Vayyar Walabot",
                "driver": "walabot",
                "note": "opened by the Walabot SDK (libusb)",
            }
        ],
    }
    assert [p["device"] for p in doc["serial"]] == ["/dev/ttyACM0", "/dev/ttyS0"]  # sorted
    assert doc["serial"][0]["usb_id"] == "0483:5740" and doc["serial"][0]["hint"]["driver"] == "hps3d"
    assert doc["serial"][1]["hint"] is None and doc["serial"][1]["usb_id"] is None


def test_without_libusb_says_so_and_still_lists_serial(no_backend):
    result = run()
    assert result.exit_code == 0, result.output
    usb_lines = [line for line in result.output.splitlines() if "libusb" in line]
    assert len(usb_lines) == 1 and "install libusb-1.0" in usb_lines[0]
    assert "/dev/ttyACM0" in result.output
    doc = json.loads(run("--json").output)
    assert doc["usb"]["available"] is False and "libusb" in doc["usb"]["error"] and doc["usb"]["devices"] == []
    assert [p["device"] for p in doc["serial"]] == ["/dev/ttyACM0"]


def test_nothing_plugged_in(monkeypatch):
    monkeypatch.setattr(usb.core, "find", lambda **kw: iter([KEYBOARD]))
    monkeypatch.setattr(list_ports, "comports", lambda *a, **kw: [])
    result = run()
    assert result.exit_code == 0
    assert "no known device (Walabot 2c9c:1000) found" in result.output and "Serial ports:\n  none" in result.output


def test_serial_port_with_walabot_id_is_named(monkeypatch):
    monkeypatch.setattr(usb.core, "find", lambda **kw: iter([]))
    port = SimpleNamespace(device="/dev/ttyUSB3", description="x", vid=0x2C9C, pid=0x1000, serial_number=None)
    monkeypatch.setattr(list_ports, "comports", lambda *a, **kw: [port])
    assert discover().serial[0].hint.driver == "walabot"
