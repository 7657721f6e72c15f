"""Property tests of the HPS-3D framers: any byte stream, any chunking.

Streams are built from atoms that matter to a framer (headers, trailers, fake
headers with any LEN, valid packets whole, cut or with a bit flipped) and plain
random bytes. A tail of zeros one full frame long ends every stream, so any span a
fake header claims has arrived and nothing may stay pending.
"""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from saeda_collect.devices.hps3d import protocol as p
from saeda_collect.devices.hps3d.emulator import synthetic_depth

# Modest example counts: the file runs in seconds on two slow cores.
SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
DEPTH_PACKETS = [p.encode_packet(0, p.RID_FULL_DEPTH, p.encode_depth_payload(synthetic_depth(k), k)) for k in range(2)]
TAIL = bytes(p.FULL_DEPTH_SIZE)

replies = st.builds(
    p.encode_packet,
    address=st.integers(0, 255),
    rid=st.integers(0, 255).filter(lambda rid: rid != p.RID_FULL_DEPTH),
    payload=st.binary(max_size=300),
)
packets = st.one_of(replies, replies, replies, st.sampled_from(DEPTH_PACKETS))


@st.composite
def damaged(draw: st.DrawFn) -> bytes:
    """A valid packet cut short or with one bit flipped."""
    raw = bytearray(draw(packets))
    if draw(st.booleans()):
        return bytes(raw[: draw(st.integers(0, len(raw) - 1))])
    bit = draw(st.integers(0, len(raw) * 8 - 1))
    raw[bit // 8] ^= 1 << bit % 8
    return bytes(raw)


def fake_headers(header: bytes, length_bytes: int) -> st.SearchStrategy[bytes]:
    length = st.integers(0, (1 << 8 * length_bytes) - 1).map(lambda n: n.to_bytes(length_bytes, "little"))
    return st.tuples(length, st.binary(max_size=4)).map(lambda t: header + t[0] + t[1])


noise = st.one_of(
    st.binary(max_size=200),
    st.sampled_from([p.PACKET_HEADER, p.PACKET_TRAILER, p.COMMAND_HEADER, b"\xf5", b"\x5f"]),
    fake_headers(p.PACKET_HEADER, 2),
    fake_headers(p.COMMAND_HEADER, 1),
    damaged(),
)


@st.composite
def noise_then_packet(draw: st.DrawFn) -> tuple[bytes, bytes]:
    """Noise, then a valid packet; half the time the noise is a fake header whose LEN
    ends exactly on that packet's trailer (the framer must not skip the span)."""
    raw = draw(packets)
    if draw(st.booleans()):
        return draw(noise), raw
    body = draw(st.binary(min_size=2, max_size=40))
    return p.PACKET_HEADER + (len(body) + len(raw)).to_bytes(2, "little") + body, raw


hostile = st.lists(st.one_of(noise, packets), max_size=12).map(b"".join)
chunk_sizes = st.integers(1, 4096)


def feed_all(framer: p.PacketFramer | p.CommandFramer, stream: bytes, chunk: int) -> list[p.Packet]:
    return [pkt for i in range(0, len(stream), chunk) for pkt in framer.feed(stream[i : i + chunk], i)]


def is_packet(raw: bytes) -> bool:
    """Checked here without the framer: header, LEN, trailer and CRC."""
    return (
        len(raw) >= 4 + p.MIN_PACKET_LEN
        and raw[:2] == p.PACKET_HEADER
        and raw[-2:] == p.PACKET_TRAILER
        and int.from_bytes(raw[2:4], "little") + 4 == len(raw)
        and p.crc16(raw[4:-4]) == int.from_bytes(raw[-4:-2], "little")
    )


def holds_a_packet(data: bytes) -> bool:
    """Whether a valid packet lies anywhere in data."""
    i = data.find(p.PACKET_HEADER)
    while i >= 0:
        if is_packet(data[i : i + 4 + int.from_bytes(data[i + 2 : i + 4], "little")]):
            return True
        i = data.find(p.PACKET_HEADER, i + 1)
    return False


def no_packet_but_its_own(part: tuple[bytes, bytes]) -> bool:
    """Noise before a packet forms no valid packet of its own. Hypothesis copies bytes
    between draws, so noise may hold one, or a packet cut by its last byte: the next
    header's F5 then completes its trailer (5F F5), which no framer can tell apart."""
    junk, raw = part
    return not holds_a_packet(junk + raw[:-1])


def assert_checked_packet(raw: bytes) -> None:
    assert is_packet(raw)
    if raw[5] == p.RID_FULL_DEPTH:
        assert p.decode_depth_frame(raw).depth.shape == (p.DEPTH_ROWS, p.DEPTH_COLS)
    else:
        p.decode_reply(raw)


@SETTINGS
@given(stream=hostile, chunk=chunk_sizes)
@pytest.mark.slow
def test_packet_framer_takes_any_stream(stream: bytes, chunk: int) -> None:
    """Never raises, yields only checked packets, and accounts for every byte: each one is
    in a packet or counted as discarded, none left pending (no stall)."""
    framer = p.PacketFramer()
    got = feed_all(framer, stream + TAIL, chunk)
    for pkt in got:
        assert_checked_packet(pkt.raw)
    assert framer.discarded_bytes + sum(len(pkt.raw) for pkt in got) == len(stream + TAIL)


@SETTINGS
@given(parts=st.lists(noise_then_packet().filter(no_packet_but_its_own), min_size=1, max_size=6), chunk=chunk_sizes)
@pytest.mark.slow
def test_packets_in_noise_are_all_recovered(parts: list[tuple[bytes, bytes]], chunk: int) -> None:
    """Each valid packet comes out, in order, whatever noise comes before it."""
    stream = b"".join(junk + raw for junk, raw in parts)
    got = feed_all(p.PacketFramer(), stream + TAIL, chunk)
    assert [pkt.raw for pkt in got] == [raw for _, raw in parts]


@SETTINGS
@given(stream=hostile, chunk=chunk_sizes)
@pytest.mark.slow
def test_command_framer_takes_any_stream(stream: bytes, chunk: int) -> None:
    framer = p.CommandFramer()
    tail = bytes(0xFF + 3)  # longer than any span a command LEN can claim
    got = feed_all(framer, stream + tail, chunk)
    for pkt in got:
        assert pkt.raw[:2] == p.COMMAND_HEADER and pkt.raw[2] + 3 == len(pkt.raw)
        assert p.crc16(pkt.raw[3:-2]) == int.from_bytes(pkt.raw[-2:], "little")
        p.decode_command(pkt.raw)
    assert framer.discarded_bytes + sum(len(pkt.raw) for pkt in got) == len(stream + tail)


@SETTINGS
@given(raw=st.one_of(st.binary(max_size=64), damaged()))
def test_decode_depth_frame_refuses_anything_else_with_value_error(raw: bytes) -> None:
    try:
        p.decode_depth_frame(raw)
    except ValueError as err:
        assert "not a full depth packet" in str(err)
