"""Pure tests of the HPS-3D wire protocol: frames, CRC, decoding, and resync."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import pytest

from saeda_collect.devices.hps3d import protocol as p
from saeda_collect.devices.hps3d.emulator import synthetic_depth


def depth_packet(cnt: int, k: int = 0, address: int = 0) -> bytes:
    return p.encode_packet(address, p.RID_FULL_DEPTH, p.encode_depth_payload(synthetic_depth(k), cnt, temperature=-12))


def counts(packets: list[p.Packet]) -> list[int]:
    return [p.decode_depth_frame(pkt).frame_cnt for pkt in packets if pkt.rid == p.RID_FULL_DEPTH]


def feed_all(framer: p.PacketFramer | p.CommandFramer, stream: bytes, chunk: int) -> list[p.Packet]:
    return [pkt for i in range(0, len(stream), chunk) for pkt in framer.feed(stream[i : i + chunk], i)]


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        ((p.CMD_ADDRESS, p.BROADCAST, p.READ), "F5 0A 05 BA FF 02 1F D6"),
        ((p.CMD_RUN_MODE, 0, p.WRITE, bytes([p.RUN_CONTINUOUS])), "F5 0A 06 A3 00 01 02 19 E6"),
        ((p.CMD_RUN_MODE, 0, p.WRITE, bytes([p.RUN_IDLE])), "F5 0A 06 A3 00 01 00 5B C6"),
        ((p.CMD_RUN_MODE, 0, p.WRITE, bytes([p.RUN_SINGLE])), "F5 0A 06 A3 00 01 01 7A D6"),
        ((p.CMD_PACKET_TYPE, 0, p.WRITE, bytes([p.PACKET_FULL])), "F5 0A 06 BB 00 01 00 3F 58"),
    ],
)
def test_known_good_command_frames(args: tuple, expected: str) -> None:
    assert p.encode_command(*args) == bytes.fromhex(expected)


@pytest.mark.parametrize(("data", "crc"), [(b"123456789", 0x29B1), (b"", 0xFFFF), (bytes.fromhex("BAFF02"), 0xD61F)])
def test_crc16_ccitt_false(data: bytes, crc: int) -> None:
    assert p.crc16(data) == crc


def test_command_frames_decode_back() -> None:
    framer = p.CommandFramer()
    stream = (
        p.encode_command(p.CMD_VERSION, 0, p.READ)
        + b"\x00junk"
        + p.encode_command(p.CMD_INTEGRATION_TIME, 3, p.WRITE, (2000).to_bytes(4, "little"))
    )
    cmds = [p.decode_command(pkt.raw) for pkt in feed_all(framer, stream, 3)]
    assert cmds == [p.Command(p.CMD_VERSION, 0, p.READ, b""), p.Command(p.CMD_INTEGRATION_TIME, 3, p.WRITE, (2000).to_bytes(4, "little"))]
    assert framer.discarded_bytes == 5


def test_depth_frame_layout_and_decode() -> None:
    raw = depth_packet(cnt=123456, k=2, address=7)
    assert len(raw) == p.FULL_DEPTH_SIZE == 19234
    assert raw[:2] == b"\xf5\x5f" and raw[-2:] == b"\x5f\xf5"
    assert int.from_bytes(raw[2:4], "little") == 19230 and raw[5] == 0x18
    frame = p.decode_depth_frame(raw)
    image = synthetic_depth(2)
    valid = image[image < p.INVALID_LOW_AMPLITUDE]
    assert frame.address == 7 and frame.frame_cnt == 123456 and frame.temperature == -12
    assert frame.depth.shape == (60, 160) and frame.depth.dtype == np.uint16
    np.testing.assert_array_equal(frame.depth, image)
    assert (frame.distance_min, frame.distance_max) == (int(valid.min()), int(valid.max()))
    assert frame.low_amplitude_count == 20 and frame.saturated_count == 12
    assert p.INVALID_PIXEL in frame.depth  # invalid codes stay in the raw data
    assert frame.depth.base is not None  # a view on the packet, not a per-pixel copy


def test_decode_depth_frame_rejects_other_packets() -> None:
    with pytest.raises(ValueError, match="not a full depth packet"):
        p.decode_depth_frame(p.encode_reply(0, p.CMD_VERSION, b"\x01"))


@pytest.mark.parametrize("success", [True, False])
def test_reply_roundtrip(success: bool) -> None:
    framer = p.PacketFramer()
    (pkt,) = framer.feed(p.encode_reply(0, p.CMD_FACTORY_INFO, b"SN-42", success=success))
    assert p.decode_reply(pkt.raw) == p.Reply(0, p.CMD_FACTORY_INFO, success, b"SN-42")


@pytest.mark.parametrize("chunk", [1, 7, 4095, 19234, 100000])
def test_framer_any_chunking_and_header_stamp(chunk: int) -> None:
    stream = b"".join(depth_packet(i) for i in range(4))
    got = feed_all(p.PacketFramer(), stream, chunk)
    assert counts(got) == [0, 1, 2, 3]
    # The stamp is that of the chunk holding each packet's first header byte.
    assert [pkt.stamp for pkt in got] == [(i * 19234) // chunk * chunk for i in range(4)]


def garbage(n: int, seed: int) -> bytes:
    return np.random.default_rng(seed).integers(0, 256, n, dtype=np.uint8).tobytes()


def corrupt_crc(raw: bytes) -> bytes:
    b = bytearray(raw)
    b[-4] ^= 0x01
    return bytes(b)


def corrupt_trailer(raw: bytes) -> bytes:
    return raw[:-1] + b"\x00"


def flip_pixel(raw: bytes) -> bytes:
    b = bytearray(raw)
    b[5000] ^= 0x80
    return bytes(b)


CORRUPTIONS = {
    "mid_frame_start": (lambda f: f[9000:], 0, 0),
    "truncated": (lambda f: f[:5000], 0, 1),
    "corrupt_crc": (corrupt_crc, 1, 0),
    "flipped_pixel": (flip_pixel, 1, 0),
    "corrupt_trailer": (corrupt_trailer, 0, 1),
    "header_only": (lambda f: f[:2], 0, 0),
    "len_mismatch": (lambda f: f[:2] + (19000).to_bytes(2, "little") + f[4:], 0, 0),
    "len_too_large": (lambda f: f[:2] + (40000).to_bytes(2, "little") + f[4:], 0, 0),
}


@pytest.mark.parametrize("name", sorted(CORRUPTIONS))
@pytest.mark.parametrize("chunk", [1000, 4095, 65536])
def test_resync_after_each_corruption(name: str, chunk: int) -> None:
    mangle, crc, trailer = CORRUPTIONS[name]
    stream = depth_packet(0) + mangle(depth_packet(1)) + depth_packet(2) + depth_packet(3)
    framer = p.PacketFramer()
    assert counts(feed_all(framer, stream, chunk)) == [0, 2, 3]
    assert (framer.crc_errors, framer.trailer_errors) == (crc, trailer)


@pytest.mark.parametrize("seed", range(12))
def test_resync_over_random_garbage(seed: int) -> None:
    """Random garbage (it may hold header bytes and plausible lengths) between
    frames never loses a good frame and never raises."""
    rng = np.random.default_rng(seed)
    parts = [garbage(int(rng.integers(0, 3000)), seed)]
    for i in range(6):
        parts += [depth_packet(i), garbage(int(rng.integers(0, 3000)), seed * 100 + i)]
        if rng.random() < 0.3:
            parts.append(b"\xf5\x5f" + garbage(int(rng.integers(0, 40)), seed + 7))  # fake headers
    got = feed_all(p.PacketFramer(), b"".join(parts), int(rng.integers(1, 20000)))
    assert counts(got) == list(range(6))


def test_split_header_across_chunks() -> None:
    raw = depth_packet(9)
    framer = p.PacketFramer()
    assert list(framer.feed(b"\x00\x00\xf5", 1)) == []
    got = list(framer.feed(raw[1:], 2))
    assert counts(got) == [9] and got[0].stamp == 1


def cpu_seconds(run: Callable[[], object]) -> float:
    """CPU time this thread spends in run(): other processes on a loaded host do not count."""
    t0 = time.thread_time()
    run()
    return time.thread_time() - t0


def fastest_of(runs: int, *jobs: Callable[[], object]) -> list[float]:
    """Each job's least CPU time over `runs` rounds, the jobs interleaved so that each round
    sees the same cache and frequency state."""
    times = [[cpu_seconds(job) for job in jobs] for _ in range(runs)]
    return [min(column) for column in zip(*times, strict=True)]


@pytest.mark.timing
def test_framer_is_linear_in_stream_length() -> None:
    """Small reads of many frames stay cheap: 4x the frames costs about 4x, not 16x (no quadratic buffer copies)."""
    streams = {n: b"".join(depth_packet(i) for i in range(n)) for n in (25, 100)}

    def framed(n: int) -> Callable[[], None]:
        return lambda: feed_all(p.PacketFramer(), streams[n], 512)

    assert len(framed(100)()) == 100
    short, long = fastest_of(5, framed(25), framed(100))
    assert long / short < 8, f"4x the frames took {long / short:.1f}x the time"


def with_len(raw: bytes, length: int) -> bytes:
    return raw[:2] + length.to_bytes(2, "little") + raw[4:]


def test_corrupt_len_ending_on_a_later_trailer_keeps_that_packet() -> None:
    """A bad LEN that spans into the next packet and ends on its trailer fails the CRC;
    the framer resyncs after the bad header, so the packet inside the span comes out."""
    first, second = p.encode_reply(0, p.CMD_VERSION, b"\x01\x07\x02"), p.encode_reply(0, p.CMD_FACTORY_INFO, b"SN-42")
    bad = with_len(first, len(first) + len(second) - 4)
    framer = p.PacketFramer()
    assert [pkt.raw for pkt in framer.feed(bad + second)] == [second]
    assert (framer.crc_errors, framer.trailer_errors) == (1, 0)


# Sizes 20, 16, 16, 32, 14 bytes: some single-bit LEN flips (+16, +32) make a span
# that ends exactly on a later packet's trailer.
FLIP_PACKETS = [
    p.encode_reply(0, p.CMD_VERSION, b"\x01\x07\x02" + bytes(6)),
    p.encode_reply(0, p.CMD_ADDRESS, b"\x00" + bytes(4)),
    p.encode_reply(0, p.CMD_RUN_MODE, bytes(5)),
    p.encode_reply(0, p.CMD_FACTORY_INFO, b"HPS3D160-EMU-0001" + bytes(4)),
    p.encode_reply(0, p.CMD_PACKET_TYPE, b"\x00" + bytes(2)),
]


def test_every_single_bit_flip_loses_only_the_packet_it_touches() -> None:
    stream = b"".join(FLIP_PACKETS)
    starts = [sum(map(len, FLIP_PACKETS[:k])) for k in range(len(FLIP_PACKETS))]
    tail = bytes(p.FULL_DEPTH_SIZE)  # resolves any span a flipped LEN claims
    lost = []
    for bit in range(len(stream) * 8):
        flipped = bytearray(stream)
        flipped[bit // 8] ^= 1 << bit % 8
        touched = max(k for k, start in enumerate(starts) if start <= bit // 8)
        want = [raw for k, raw in enumerate(FLIP_PACKETS) if k != touched]
        got = [pkt.raw for pkt in p.PacketFramer().feed(bytes(flipped) + tail)]
        if got != want:
            lost.append(bit)
    assert lost == [], f"{len(lost)} of {len(stream) * 8} flips lost an untouched packet"


@pytest.mark.timing
def test_fake_header_claiming_a_full_frame_is_not_copied() -> None:
    """A fake header is rejected on its trailer before its span is copied, so one claiming
    a full 19 KB frame costs about what one claiming 10 bytes does (copying it: ~0.6x)."""

    def fake_headers(length: int) -> Callable[[], list[p.Packet]]:
        stream = (p.PACKET_HEADER + length.to_bytes(2, "little") + b"\x00\x00") * 20000 + bytes(p.FULL_DEPTH_SIZE)
        return lambda: feed_all(p.PacketFramer(), stream, 4096)

    short, full = fake_headers(10), fake_headers(p.FULL_DEPTH_LEN)
    assert short() == [] and full() == []
    short_s, full_s = fastest_of(7, short, full)
    ratio = short_s / full_s
    assert ratio > 0.75, f"full-length fake headers parse at {ratio:.2f}x the speed of short ones"
