"""`HPS3DSensor`: the HPS-3D160 over a serial port (USB CDC-ACM, a pty, or loop:// in tests).

Options (rig TOML, sensors.<name>): port (required: a device path; see config.check_port), baudrate (115200; nominal over
USB), timeout_s (2.0: no valid packet for that long, silence or noise alike, is a
DeviceTimeoutError), address (0).
Each frame is stamped with `time.monotonic_ns()` taken right after the read that
delivered its first header byte ("header" stamp point), which is closer to the
exposure than a stamp after the last byte.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from typing import NoReturn

import serial

from saeda_collect.config import SensorConfig, check_port
from saeda_collect.devices.base import Frame, Sensor, SensorInfo, StreamStats
from saeda_collect.devices.hps3d import protocol as p
from saeda_collect.errors import ConfigError, DeviceError, DeviceNotFoundError, DeviceTimeoutError

_READ_MAX = 1 << 16


def _text(value: bytes) -> str:
    """Device strings: printable ASCII when they are, else dotted bytes (layout unconfirmed)."""
    stripped = value.rstrip(b"\x00 ")
    if stripped and all(32 <= b < 127 for b in stripped):
        return stripped.decode("ascii")
    return ".".join(str(b) for b in value)


class HPS3DSensor(Sensor):
    """Driver for one HPS-3D160. Life cycle as in `saeda_collect.devices.base`."""

    STARTUP_DELAY_S = 1.0  # vendor order: broadcast idle, wait ~1 s, then talk
    POLL_S = 0.05  # how often a blocked read checks for stop()

    def __init__(self, config: SensorConfig) -> None:
        super().__init__(config)
        self.port = config.get("port")
        if not self.port:
            raise ConfigError(f"sensors.{config.name}.port: required for driver hps3d (e.g. /dev/ttyACM0)")
        check_port(self.port, f"sensors.{config.name}.port")  # also for configs built in code
        self.baudrate = int(config.get("baudrate", 115200))
        self.timeout_s = float(config.get("timeout_s", 2.0))
        self.address = int(config.get("address", 0))
        self._serial: serial.SerialBase | None = None
        self._framer = p.PacketFramer()
        self._stop = threading.Event()
        self._write_lock = threading.Lock()
        self._serial_no = ""
        self._firmware = ""
        self._last_cnt: int | None = None
        self._rejected_at_last = 0
        self._drops = 0

    # -- life cycle ---------------------------------------------------------------
    def open(self) -> None:
        if self._serial is not None:
            return
        self._stop.clear()  # a close() before this reopen set it
        try:
            self._serial = serial.serial_for_url(self.port, baudrate=self.baudrate, timeout=self.POLL_S, write_timeout=self.timeout_s)
        except (serial.SerialException, OSError) as err:
            raise DeviceNotFoundError(
                f"{self.port}: cannot open the HPS-3D port ({err}); check the cable and sensors.{self.config.name}.port"
            ) from err
        try:
            self._startup()
        except BaseException:
            self.close()
            raise

    def _startup(self) -> None:
        self._write(p.encode_command(p.CMD_RUN_MODE, p.BROADCAST, p.WRITE, bytes((p.RUN_IDLE,))))
        time.sleep(self.STARTUP_DELAY_S)
        self._flush_input()  # drop the idle reply and any frames still in flight
        reply = self._query(p.CMD_ADDRESS, p.BROADCAST, p.READ)
        found = reply.value[0] if reply.value else reply.address
        if found != self.address:
            raise DeviceError(
                f"{self.port}: HPS-3D answers at address {found}, config says {self.address}; set sensors.{self.config.name}.address = {found}"
            )
        self._firmware = _text(self._query(p.CMD_VERSION, self.address, p.READ).value)
        self._serial_no = _text(self._query(p.CMD_FACTORY_INFO, self.address, p.READ).value)
        self._query(p.CMD_PACKET_TYPE, self.address, p.WRITE, bytes((p.PACKET_FULL,)))
        self._last_cnt = None  # a replugged device may have restarted its counter

    def start(self) -> None:
        self._require_open()
        self._stop.clear()
        # Its reply is skipped by frames(); the first frame (or the timeout) confirms it.
        self._write(p.encode_command(p.CMD_RUN_MODE, self.address, p.WRITE, bytes((p.RUN_CONTINUOUS,))))

    def stop(self) -> None:
        """Ask frames() to end (any thread) and put the device in idle."""
        self._stop.set()
        self._send_idle()

    def close(self) -> None:
        if self._serial is None:
            return
        self._stop.set()
        self._send_idle()
        try:
            self._serial.close()
        except (serial.SerialException, OSError):
            pass  # the port may already be gone (unplugged)
        self._serial = None

    def info(self) -> SensorInfo:
        return SensorInfo(
            model="HPS-3D160",
            serial=self._serial_no,
            firmware=self._firmware,
            shape=p.DEPTH_SHAPE,
            dtype="uint16",
            fps=self.config.fps,
            stamp_point="header",
            modality="lidar",
            units="mm",
            invalid_min=p.INVALID_MIN,
        )

    def stats(self) -> StreamStats:
        return StreamStats(device_drops=self._drops, crc_errors=self._framer.rejected, discarded_bytes=self._framer.discarded_bytes)

    # -- streaming ------------------------------------------------------------------
    def frames(self) -> Iterator[Frame]:
        """Full depth frames until stop(); data is (60, 160) uint16 mm, read-only.
        The device is sent idle however this generator ends."""
        self._require_open()
        try:
            while not self._stop.is_set():
                for packet in self._read_packets():
                    if packet.rid != p.RID_FULL_DEPTH:
                        continue  # command replies (e.g. to run mode)
                    depth = p.decode_depth_frame(packet.raw)
                    self._count_gap(depth.frame_cnt)
                    yield Frame(data=depth.depth, stamp_ns=packet.stamp, counter=depth.frame_cnt)
        finally:
            self._send_idle()

    def _count_gap(self, cnt: int) -> None:
        """Device drops: frame_cnt gaps, less the frames the framer rejected in
        between (those are already crc_errors), so no loss is counted twice."""
        rejected = self._framer.rejected
        if self._last_cnt is not None:
            gap = (cnt - self._last_cnt - 1) & 0xFFFFFFFF
            if gap < 1 << 31:  # else the counter went back (device restart): no drop
                self._drops += max(0, gap - (rejected - self._rejected_at_last))
        self._last_cnt, self._rejected_at_last = cnt, rejected

    def _read_packets(self) -> list[p.Packet]:
        """Read until at least one complete packet, stop() or timeout_s without one.
        Bytes that form no valid packet (noise, a wrong baud rate) do not reset the clock."""
        deadline = time.monotonic() + self.timeout_s
        received = 0
        while True:
            chunk = self._read_chunk()
            if chunk is not None:
                received += len(chunk[0])
                if packets := list(self._framer.feed(*chunk)):
                    return packets
            if self._stop.is_set():
                return []
            if time.monotonic() > deadline:
                raise self._timeout(received)

    def _timeout(self, received: int) -> DeviceTimeoutError:
        if received:
            cause = f"{received} bytes arrived but formed no valid packet; check the baud rate and that the port is the sensor's"
        else:
            cause = "check that it is powered and streaming"
        return DeviceTimeoutError(
            f"{self.port}: no valid frame from the HPS-3D for {self.timeout_s} s; {cause} (sensors.{self.config.name}.timeout_s)"
        )

    def _read_chunk(self) -> tuple[bytes, int] | None:
        """Whatever has arrived, stamped on its first byte; None after POLL_S of silence."""
        ser = self._require_open()
        try:
            data = ser.read(1)  # returns on the first byte: the stamp marks its arrival
            stamp = time.monotonic_ns()
            if not data:
                return None
            waiting = ser.in_waiting
            if waiting:
                data += ser.read(min(waiting, _READ_MAX))
        except (serial.SerialException, OSError) as err:
            self._lost(err)
        return data, stamp

    def _lost(self, err: BaseException) -> NoReturn:
        """The port failed: release it and say so (the recorder closes and reopens)."""
        try:
            self._serial.close()  # type: ignore[union-attr]
        except (serial.SerialException, OSError):
            pass
        self._serial = None
        raise DeviceNotFoundError(f"{self.port}: HPS-3D unplugged or port vanished ({err}); reconnect it, then reopen") from err

    # -- commands -------------------------------------------------------------------
    def _query(self, cmd: int, address: int, rw: int, value: bytes = b"") -> p.Reply:
        """Send a command and wait for its reply, skipping other packets."""
        self._write(p.encode_command(cmd, address, rw, value))
        deadline = time.monotonic() + self.timeout_s
        while time.monotonic() < deadline:
            for packet in self._read_packets():
                if packet.rid == cmd:
                    reply = p.decode_reply(packet.raw)
                    if not reply.success:
                        raise DeviceError(
                            f"{self.port}: HPS-3D refused command 0x{cmd:02X} (value {value.hex() or '-'}); check the firmware supports it"
                        )
                    return reply
        raise DeviceTimeoutError(
            f"{self.port}: no reply from the HPS-3D to command 0x{cmd:02X} within {self.timeout_s} s; check the port is the sensor's"
        )

    def _write(self, frame: bytes) -> None:
        ser = self._require_open()
        try:
            with self._write_lock:
                ser.write(frame)
        except (serial.SerialException, OSError) as err:
            self._lost(err)

    def _send_idle(self) -> None:
        """Best effort on every exit path: a dead port must not mask the real error."""
        ser = self._serial
        if ser is None:
            return
        try:
            with self._write_lock:
                ser.write(p.encode_command(p.CMD_RUN_MODE, self.address, p.WRITE, bytes((p.RUN_IDLE,))))
                ser.flush()
        except (serial.SerialException, OSError):
            pass

    def _flush_input(self) -> None:
        try:
            self._require_open().reset_input_buffer()
        except (serial.SerialException, OSError) as err:
            self._lost(err)
        self._framer.reset()

    def _require_open(self) -> serial.SerialBase:
        if self._serial is None:
            raise DeviceError(f"{self.port}: HPS-3D port is not open; call open() first")
        return self._serial
