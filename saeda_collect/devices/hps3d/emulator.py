"""A pty HPS-3D160 emulator for tests, benchmarks and development without the sensor.

It opens a pseudo-terminal, points a stable symlink (`emulator.path`) at its slave
end, answers the driver's commands like the device, streams full depth frames in
continuous mode, and injects the faults a real link shows: starting mid-frame,
garbage, corrupt CRC, truncated frames, skipped frame counters, unplug and replug.
One thread owns the pty; every other thread talks to it through `_call`.
The driver never imports this module.
"""

from __future__ import annotations

import os
import queue
import select
import shutil
import struct
import tempfile
import threading
import time
import tty
from collections.abc import Callable
from pathlib import Path
from types import TracebackType

import numpy as np

from saeda_collect.devices.hps3d import protocol as p

_CNT_AT, _TIME_AT = 22, p.DEPTH_OFFSET  # where frame_cnt and the embedded send time sit
_VARIANTS = 8  # precomputed depth images cycled by frame_cnt


def synthetic_depth(k: int = 0) -> np.ndarray:
    """A tilted floor plane (mm) drifting with k, with a few invalid-pixel codes.

    Values stay below 0x0600 or are invalid codes (0xFFxx), so the bytes never
    form a packet header by accident and fault counts in tests stay exact.
    """
    rows, cols = np.mgrid[0 : p.DEPTH_ROWS, 0 : p.DEPTH_COLS]
    depth = (700 + 6 * rows + 2 * cols + 5 * k).astype(np.uint16)
    depth[0:2, 150:160] = p.INVALID_LOW_AMPLITUDE
    depth[30:33, 80:84] = p.INVALID_SATURATED
    depth[59, 0] = p.INVALID_PIXEL
    return depth


def embedded_send_ns(depth: np.ndarray) -> int:
    """The send time (`time.monotonic_ns()`) an emulator with embed_send_time=True
    put in the first 4 depth pixels, as a little-endian u64."""
    return int(np.ascontiguousarray(depth.reshape(-1)[:4], dtype="<u2").view("<u8")[0])


class HPS3DEmulator:
    """Context manager: `with HPS3DEmulator(fps=17) as emu: use emu.path as the port`.

    commands: every command frame received, in order (protocol.Command).
    frames_sent / frames_dropped: frames written / skipped because nobody read the pty.
    """

    def __init__(
        self,
        *,
        fps: float = p.NOMINAL_FPS,
        address: int = 0,
        serial: str = "HPS3D160-EMU-0001",
        firmware: bytes = b"\x01\x07\x02",
        embed_send_time: bool = False,
        start_mid_frame: bool = False,
        link_dir: str | os.PathLike[str] | None = None,
        max_backlog_frames: int = 4,
    ) -> None:
        self.fps = float(fps)
        self.address = address
        self.serial = serial
        self.firmware = firmware
        self.embed_send_time = embed_send_time
        self.start_mid_frame = start_mid_frame
        self._own_dir = link_dir is None
        self._dir = Path(tempfile.mkdtemp(prefix="hps3d-emu-") if link_dir is None else link_dir)
        self.path = str(self._dir / "ttyHPS3D")
        self.commands: list[p.Command] = []
        self.frames_sent = 0
        self.frames_dropped = 0
        self.frame_cnt = 0
        self.mode = p.RUN_IDLE
        self._max_backlog = max_backlog_frames * p.FULL_DEPTH_SIZE
        self._templates = [
            bytearray(p.encode_packet(address, p.RID_FULL_DEPTH, p.encode_depth_payload(synthetic_depth(k), 0, 35)))
            for k in range(_VARIANTS)
        ]
        self._framer = p.CommandFramer()
        self._faults: dict[str, int] = {"corrupt_crc": 0, "skip": 0, "truncate": 0, "tail": 0}
        self._garbage = bytearray()
        self._out = bytearray()
        self._master: int | None = None
        self._slave: int | None = None
        self._next_due = 0.0
        self._calls: queue.Queue[tuple[Callable[[], None], threading.Event]] = queue.Queue()
        self._wake_r, self._wake_w = os.pipe()
        self._closing = False
        self._thread = threading.Thread(target=self._run, name="hps3d-emulator", daemon=True)

    # -- life cycle -------------------------------------------------------------
    def __enter__(self) -> HPS3DEmulator:
        self.start()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self.close()

    def start(self) -> None:
        self._plug()
        self._thread.start()

    def close(self) -> None:
        if self._closing:
            return
        self._closing = True
        if self._thread.is_alive():
            os.write(self._wake_w, b"x")
            self._thread.join(timeout=5)
        self._unplug()
        os.close(self._wake_r)
        os.close(self._wake_w)
        if self._own_dir:
            shutil.rmtree(self._dir, ignore_errors=True)

    # -- fault injection (any thread) ---------------------------------------------
    def inject_garbage(self, n: int, seed: int = 0, with_headers: bool = False) -> None:
        """Send n random bytes before the next frame; without header bytes (0xF5) unless asked."""
        rng = np.random.default_rng(seed)
        data = rng.integers(0, 256, n, dtype=np.uint8)
        if not with_headers:
            data[data == 0xF5] = 0x00
        self._call(lambda: self._garbage.extend(data.tobytes()))

    def inject(self, fault: str, count: int = 1) -> None:
        """Apply a fault to the next `count` frames: 'corrupt_crc', 'truncate' (send the
        first half only), 'tail' (send the second half only), or 'skip' (advance
        frame_cnt by count without sending, as a device-side drop)."""
        if fault not in self._faults:
            raise ValueError(f"fault {fault!r}: expected one of {sorted(self._faults)}")
        self._call(lambda: self._faults.__setitem__(fault, self._faults[fault] + count))

    def unplug(self) -> None:
        """Close the master end and remove the symlink, as a pulled USB cable does."""
        self._call(self._unplug)

    def replug(self) -> None:
        """Open a fresh pty and re-point the symlink at it (the device restarts idle)."""
        self._call(self._plug)

    def _call(self, fn: Callable[[], None]) -> None:
        if not self._thread.is_alive():
            fn()
            return
        done = threading.Event()
        self._calls.put((fn, done))
        os.write(self._wake_w, b"x")
        if not done.wait(5):
            raise TimeoutError("HPS3DEmulator thread did not answer within 5 s")

    # -- pty ----------------------------------------------------------------------
    def _plug(self) -> None:
        if self._master is not None:
            return
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo, no CR/LF translation: bytes pass as sent
        os.set_blocking(master, False)
        tmp = f"{self.path}.{os.getpid()}.tmp"
        os.symlink(os.ttyname(slave), tmp)
        os.replace(tmp, self.path)  # atomic re-point: the driver never sees a half-made link
        self._master, self._slave = master, slave
        self.mode = p.RUN_IDLE
        self._framer.reset()
        self._out.clear()

    def _unplug(self) -> None:
        for fd in (self._master, self._slave):
            if fd is not None:
                os.close(fd)
        self._master = self._slave = None
        self.mode = p.RUN_IDLE
        self._out.clear()
        Path(self.path).unlink(missing_ok=True)

    # -- thread -------------------------------------------------------------------
    def _run(self) -> None:
        while not self._closing:
            self._run_calls()
            fd = self._master
            wait = self._seconds_to_next_frame()
            rlist = [self._wake_r] + ([fd] if fd is not None else [])
            wlist = [fd] if fd is not None and self._out else []
            readable, writable, _ = select.select(rlist, wlist, [], wait)
            if self._wake_r in readable:
                os.read(self._wake_r, 4096)
            if fd is not None and fd in readable:
                self._receive(fd)
            if self._master is not None and writable:
                self._flush()
            self._tick()
        self._run_calls()

    def _run_calls(self) -> None:
        while True:
            try:
                fn, done = self._calls.get_nowait()
            except queue.Empty:
                return
            try:
                fn()
            finally:
                done.set()

    def _seconds_to_next_frame(self) -> float:
        if self.mode != p.RUN_CONTINUOUS or self._master is None:
            return 0.5
        return max(0.0, self._next_due - time.monotonic())

    def _receive(self, fd: int) -> None:
        try:
            data = os.read(fd, 4096)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:  # EIO: no slave open right now; nothing to read
            return
        for packet in self._framer.feed(data):
            self._answer(p.decode_command(packet.raw))

    def _send(self, data: bytes | bytearray) -> None:
        self._out += data
        self._flush()

    def _flush(self) -> None:
        try:
            n = os.write(self._master, self._out)  # type: ignore[arg-type]
        except (BlockingIOError, InterruptedError):
            return
        del self._out[:n]

    # -- the device -----------------------------------------------------------------
    def _answer(self, cmd: p.Command) -> None:
        self.commands.append(cmd)
        if cmd.address not in (self.address, p.BROADCAST):
            return  # addressed to another device on the bus
        value, ok = b"", True
        if cmd.cmd == p.CMD_RUN_MODE and cmd.rw == p.WRITE:
            self._set_mode(cmd.value[0] if cmd.value else p.RUN_IDLE)
        elif cmd.cmd == p.CMD_ADDRESS and cmd.rw == p.READ:
            value = bytes((self.address,))
        elif cmd.cmd == p.CMD_VERSION:
            value = self.firmware
        elif cmd.cmd == p.CMD_FACTORY_INFO:
            value = self.serial.encode("ascii")
        elif cmd.cmd == p.CMD_PACKET_TYPE and cmd.rw == p.WRITE:
            ok = cmd.value[:1] == bytes((p.PACKET_FULL,))  # only full depth packets are emulated
        self._send(p.encode_reply(self.address, cmd.cmd, value, success=ok))

    def _set_mode(self, mode: int) -> None:
        if mode == p.RUN_CONTINUOUS and self.mode != p.RUN_CONTINUOUS:
            self._next_due = time.monotonic()
            if self.start_mid_frame:
                self._faults["tail"] += 1
                self.start_mid_frame = False
        self.mode = mode
        if mode == p.RUN_SINGLE:
            self._send_frame()
            self.mode = p.RUN_IDLE

    def _tick(self) -> None:
        if self.mode != p.RUN_CONTINUOUS or self._master is None:
            return
        now = time.monotonic()
        if now < self._next_due:
            return
        period = 1.0 / self.fps
        self._next_due += period
        if now - self._next_due > period:  # fell behind (paused process): no burst
            self._next_due = now + period
        self._send_frame()

    def _take(self, fault: str) -> bool:
        if self._faults[fault]:
            self._faults[fault] -= 1
            return True
        return False

    def _send_frame(self) -> None:
        if self._faults["skip"]:
            self.frame_cnt += self._faults["skip"]
            self._faults["skip"] = 0
        cnt, self.frame_cnt = self.frame_cnt, self.frame_cnt + 1
        if len(self._out) > self._max_backlog:
            self.frames_dropped += 1  # nobody reads: the device drops, frame_cnt shows the gap
            return
        if self._garbage:
            self._send(self._garbage)
            self._garbage.clear()
        frame = self._templates[cnt % _VARIANTS]
        struct.pack_into("<I", frame, _CNT_AT, cnt & 0xFFFFFFFF)
        if self.embed_send_time:
            struct.pack_into("<Q", frame, _TIME_AT, time.monotonic_ns())
        fault = next((f for f in ("tail", "truncate", "corrupt_crc") if self._take(f)), None)  # one per frame
        crc = p.crc16(memoryview(frame)[4:-4]) ^ (0xFFFF if fault == "corrupt_crc" else 0)
        struct.pack_into("<H", frame, len(frame) - 4, crc)
        half = len(frame) // 2
        self._send(frame[:half] if fault == "truncate" else frame[half:] if fault == "tail" else frame)
        self.frames_sent += 1
