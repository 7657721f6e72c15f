"""HPS-3D160 serial wire protocol: constants, pure encoders/decoders and framers.

No I/O here: the driver and the emulator both sit on top of this module. The
layout follows shared/hardware.md (HPS-3D section); all fields little-endian.

Host -> device command:  F5 0A | LEN u8 | CMD | ADDR | RW | value... | CRC u16
Device -> host packet:   F5 5F | LEN u16 | ADDR | RID | payload... | CRC u16 | 5F F5
LEN of a packet counts the bytes after its 4-byte header, so a packet is LEN + 4 bytes.
CRC is CRC-16/CCITT-FALSE, sent low byte first.
"""

from __future__ import annotations

import binascii
import struct
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

COMMAND_HEADER = b"\xf5\x0a"
PACKET_HEADER = b"\xf5\x5f"
PACKET_TRAILER = b"\x5f\xf5"

BROADCAST = 0xFF
WRITE = 0x01
READ = 0x02

CMD_VERSION = 0xA0
CMD_FACTORY_INFO = 0xA1  # carries the serial number
CMD_OUTPUT_TYPE = 0xA2
CMD_RUN_MODE = 0xA3
CMD_INTEGRATION_TIME = 0xA4
CMD_SAVE_PROFILE = 0xA9
CMD_CLEAR_PROFILE = 0xAA
CMD_RESTORE_PROFILE = 0xAB
CMD_ROI = 0xAC
CMD_HDR = 0xAD
CMD_SMOOTH_FILTER = 0xAF
CMD_DISTANCE_OFFSET = 0xB6
CMD_TRANSPORT = 0xB9
CMD_ADDRESS = 0xBA
CMD_PACKET_TYPE = 0xBB
CMD_DISTANCE_FILTER = 0xBC

RUN_IDLE = 0
RUN_SINGLE = 1
RUN_CONTINUOUS = 2
PACKET_FULL = 0
PACKET_SIMPLE = 1

RID_SIMPLE_ROI = 0x16
RID_FULL_DEPTH = 0x18
RID_SIMPLE_DEPTH = 0x19

INVALID_LOW_AMPLITUDE = 65300
INVALID_SATURATED = 65400
INVALID_ADC_OVERFLOW = 65500
INVALID_PIXEL = 65530
INVALID_CODES = (INVALID_LOW_AMPLITUDE, INVALID_SATURATED, INVALID_ADC_OVERFLOW, INVALID_PIXEL)
# Every depth value at or above this is one of the codes above, never a distance.
INVALID_MIN = min(INVALID_CODES)

DEPTH_ROWS, DEPTH_COLS = 60, 160
DEPTH_SHAPE = (DEPTH_ROWS, DEPTH_COLS)  # rows x columns of a depth frame
NOMINAL_FPS = 17.0  # full depth frames a second, the rate the rig runs it at (design.md)
DEPTH_PIXELS = DEPTH_ROWS * DEPTH_COLS
DEPTH_OFFSET = 30  # first depth byte inside a full depth packet
FULL_DEPTH_SIZE = 19234  # whole packet, header to trailer
FULL_DEPTH_LEN = FULL_DEPTH_SIZE - 4  # its LEN field
MIN_PACKET_LEN = 6  # ADDR + RID + CRC + trailer, empty payload
MAX_PACKET_LEN = FULL_DEPTH_LEN  # the largest packet the device sends

# Header statistics of a full depth packet, offsets 8..29 (see hardware.md).
_DEPTH_STATS = struct.Struct("<7HIHh")


def crc16(data: bytes | bytearray | memoryview) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no xor)."""
    return binascii.crc_hqx(data, 0xFFFF)


def encode_command(cmd: int, address: int, rw: int, value: bytes = b"") -> bytes:
    """One host -> device command frame, e.g. run mode continuous at address 0:
    ``encode_command(CMD_RUN_MODE, 0, WRITE, bytes([RUN_CONTINUOUS]))``."""
    body = bytes((cmd, address, rw)) + bytes(value)
    return COMMAND_HEADER + bytes((len(body) + 2,)) + body + crc16(body).to_bytes(2, "little")


def encode_packet(address: int, rid: int, payload: bytes = b"") -> bytes:
    """One device -> host packet (used by the emulator and the tests)."""
    body = bytes((address, rid)) + bytes(payload)
    length = len(body) + 4
    return PACKET_HEADER + length.to_bytes(2, "little") + body + crc16(body).to_bytes(2, "little") + PACKET_TRAILER


def encode_reply(address: int, cmd: int, value: bytes = b"", success: bool = True) -> bytes:
    """A command reply: RID is the command code, payload[0] the success flag."""
    return encode_packet(address, cmd, bytes((1 if success else 0,)) + bytes(value))


@dataclass(frozen=True)
class Command:
    cmd: int
    address: int
    rw: int
    value: bytes


@dataclass(frozen=True)
class Reply:
    address: int
    rid: int  # the command code this replies to
    success: bool
    value: bytes  # payload after the success flag


@dataclass(frozen=True)
class Packet:
    """A complete, checked packet as the framer found it.

    raw: the whole packet, header to trailer. stamp: what the caller passed to
    `feed()` with the chunk holding the packet's first header byte.
    """

    raw: bytes
    stamp: int | None = None

    @property
    def address(self) -> int:
        return self.raw[4]

    @property
    def rid(self) -> int:
        return self.raw[5]


@dataclass(frozen=True)
class DepthFrame:
    """A decoded full depth packet (RID 0x18). depth: (60, 160) uint16 mm, with the
    invalid-pixel codes left in place; a read-only view on the packet bytes."""

    address: int
    distance_avg: int
    amplitude_avg: int  # over valid pixels
    amplitude_avg_all: int  # over the whole frame
    low_amplitude_count: int
    saturated_count: int
    distance_max: int
    distance_min: int
    frame_cnt: int
    interference_count: int
    temperature: int  # raw int16 as sent
    depth: np.ndarray


def decode_command(raw: bytes) -> Command:
    """A checked command frame (from `CommandFramer`) -> its fields."""
    return Command(cmd=raw[3], address=raw[4], rw=raw[5], value=bytes(raw[6:-2]))


def decode_reply(raw: bytes) -> Reply:
    """A checked command-reply packet -> success flag and value bytes."""
    payload = raw[6:-4]
    return Reply(address=raw[4], rid=raw[5], success=bool(payload[:1] == b"\x01"), value=bytes(payload[1:]))


def decode_depth_frame(raw: bytes | Packet) -> DepthFrame:
    """A checked full depth packet (19234 bytes, RID 0x18) -> DepthFrame."""
    if isinstance(raw, Packet):
        raw = raw.raw
    if len(raw) != FULL_DEPTH_SIZE or raw[5] != RID_FULL_DEPTH:
        rid = f"0x{raw[5]:02X}" if len(raw) > 5 else "none"  # too short to hold one
        raise ValueError(f"not a full depth packet: {len(raw)} bytes, RID {rid}; expected {FULL_DEPTH_SIZE} bytes, RID 0x18")
    stats = _DEPTH_STATS.unpack_from(raw, 8)
    depth = np.frombuffer(raw, dtype="<u2", count=DEPTH_PIXELS, offset=DEPTH_OFFSET).reshape(DEPTH_ROWS, DEPTH_COLS)
    return DepthFrame(raw[4], *stats, depth=depth)


def encode_depth_payload(depth: np.ndarray, frame_cnt: int, temperature: int = 0) -> bytes:
    """Payload (offsets 6..19229) of a full depth packet for this depth image, with
    header statistics computed over the valid pixels."""
    depth = np.ascontiguousarray(depth, dtype="<u2").reshape(DEPTH_ROWS, DEPTH_COLS)
    valid = depth[depth < INVALID_LOW_AMPLITUDE]
    d_avg, d_max, d_min = (int(valid.mean()), int(valid.max()), int(valid.min())) if valid.size else (0, 0, 0)
    low = int((depth == INVALID_LOW_AMPLITUDE).sum())
    sat = int((depth == INVALID_SATURATED).sum())
    stats = _DEPTH_STATS.pack(d_avg, 0, 0, low, sat, d_max, d_min, frame_cnt & 0xFFFFFFFF, 0, temperature)
    return b"\x00\x00" + stats + depth.tobytes()


class _Framer:
    """Shared resync machinery: find a header, ask the subclass how long the frame
    is, wait for it, check it in place, and on any failure resync from the byte
    after that header. Never raises on bad input; counts what it drops.
    """

    header = b""

    def __init__(self) -> None:
        self._buf = bytearray()
        self._pos = 0  # bytes before this are consumed
        self._base = 0  # stream offset of _buf[0]
        self._chunks: deque[tuple[int, int | None]] = deque()  # (stream end offset, stamp)
        self.discarded_bytes = 0
        self.bad_lengths = 0
        self.crc_errors = 0
        self.trailer_errors = 0

    @property
    def rejected(self) -> int:
        """Frames thrown away after their length was read: CRC or trailer failures."""
        return self.crc_errors + self.trailer_errors

    def reset(self) -> None:
        """Drop buffered bytes (e.g. after a port flush); counters are kept."""
        self._base += len(self._buf)
        self._buf.clear()
        self._pos = 0
        self._chunks.clear()

    def feed(self, data: bytes, stamp: int | None = None) -> Iterator[Packet]:
        """Append bytes read from the port; yield every complete, checked frame."""
        self._buf += data
        self._chunks.append((self._base + len(self._buf), stamp))
        while (frame := self._next()) is not None:
            yield frame
        self._compact()

    def _next(self) -> Packet | None:
        buf, hdr = self._buf, self.header
        while True:
            i = buf.find(hdr, self._pos)
            if i < 0:
                keep = len(buf) - (1 if buf[-1:] == hdr[:1] else 0)  # a header may be split
                self._drop(max(keep, self._pos))
                return None
            self._drop(i)
            size = self._frame_size(buf, i)
            if size is None:
                return None  # length field not here yet
            if size < 0:
                self.bad_lengths += 1
                self._drop(i + 1)
                continue
            if len(buf) - i < size:
                return None  # wait for the rest
            if self._valid(buf, i, size):
                self._pos = i + size
                return Packet(bytes(buf[i : i + size]), self._stamp_at(self._base + i))
            # Resync one byte on, never past the claimed span: a corrupt LEN can end on
            # a later packet's trailer (then only the CRC fails), with that packet inside.
            self._drop(i + 1)

    def _drop(self, pos: int) -> None:
        """Advance past bytes that belong to no accepted frame."""
        self.discarded_bytes += max(0, pos - self._pos)
        self._pos = max(pos, self._pos)

    def _stamp_at(self, offset: int) -> int | None:
        while self._chunks and self._chunks[0][0] <= offset:
            self._chunks.popleft()
        return self._chunks[0][1] if self._chunks else None

    def _compact(self) -> None:
        if self._pos:
            del self._buf[: self._pos]
            self._base += self._pos
            self._pos = 0
        while self._chunks and self._chunks[0][0] <= self._base:
            self._chunks.popleft()  # fully consumed chunks: keep the deque short

    def _frame_size(self, buf: bytearray, i: int) -> int | None:
        raise NotImplementedError

    def _valid(self, buf: bytearray, i: int, size: int) -> bool:
        """Whether buf[i : i + size] is a good frame, checked without copying it
        (a fake header may claim ~19 KB); counts the failure when it is not."""
        raise NotImplementedError


class PacketFramer(_Framer):
    """Device -> host packets (command replies and depth frames), pyserial
    `threaded.Packetizer` style: `for pkt in framer.feed(chunk, stamp): ...`."""

    header = PACKET_HEADER

    def _frame_size(self, buf: bytearray, i: int) -> int | None:
        if len(buf) - i < 6:
            return None
        length = buf[i + 2] | buf[i + 3] << 8
        if not MIN_PACKET_LEN <= length <= MAX_PACKET_LEN:
            return -1
        if buf[i + 5] == RID_FULL_DEPTH and length != FULL_DEPTH_LEN:
            return -1
        return length + 4

    def _valid(self, buf: bytearray, i: int, size: int) -> bool:
        end = i + size
        if buf[end - 2] != PACKET_TRAILER[0] or buf[end - 1] != PACKET_TRAILER[1]:
            self.trailer_errors += 1  # the cheap check first: most fake headers stop here
            return False
        with memoryview(buf) as view:
            crc_ok = crc16(view[i + 4 : end - 4]) == buf[end - 4] | buf[end - 3] << 8
        if not crc_ok:
            self.crc_errors += 1
        return crc_ok


class CommandFramer(_Framer):
    """Host -> device command frames (what the emulator parses)."""

    header = COMMAND_HEADER

    def _frame_size(self, buf: bytearray, i: int) -> int | None:
        if len(buf) - i < 3:
            return None
        length = buf[i + 2]
        return length + 3 if length >= 5 else -1  # CMD + ADDR + RW + CRC at least

    def _valid(self, buf: bytearray, i: int, size: int) -> bool:
        end = i + size
        with memoryview(buf) as view:
            crc_ok = crc16(view[i + 3 : end - 2]) == buf[end - 2] | buf[end - 1] << 8
        if not crc_ok:
            self.crc_errors += 1
        return crc_ok
