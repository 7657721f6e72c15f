"""Recordings from other rigs, read with their own libraries and no ROS install.

- MCAP (a `.mcap` file, or a rosbag2 folder of them): the `mcap` library's stream reader,
  record by record, so a file cut short or damaged yields every message before the damage
  (a seeking reader needs the footer a killed recorder never wrote). Chunks are
  decompressed here within bounds (the declared size checked against MAX_CHUNK_BYTES and
  the zstd frame header), not by the library, which allocates what a chunk declares.
  Messages decode by their encoding: CDR with `rosbags`' type store built from the
  schemas the file carries (a custom message works), protobuf with
  `mcap-protobuf-support` (foxglove schemas), JSON with the standard library.
- ROS 1 `.bag` and rosbag2 sqlite3 (`.db3` file or folder): `rosbags`' AnyReader, its types
  from the definitions the bag embeds.

A `Recording` (a context manager: it closes its reader) yields `Entry`s of the topics
asked for; damage met while reading ends the iteration and is described in `damage`
(where it stopped), never raised.
"""

from __future__ import annotations

import json
import re
import sqlite3
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from importlib.metadata import version
from pathlib import Path
from typing import Any

import lz4.frame
import zstandard
from mcap.exceptions import McapError
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoders
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

from saeda_collect.bounded_codecs import zstd_declared_size
from saeda_collect.errors import SaedaError

MAX_RECORD_BYTES = 256 << 20  # one MCAP record (a message or a compressed chunk)
MAX_CHUNK_BYTES = 256 << 20  # one MCAP chunk, decompressed
MAX_SCHEMA_BYTES = 4 << 20
MAX_JSON_BYTES = 32 << 20  # a JSON message (a frame as a base64 string or a list of numbers)


class RecordingError(SaedaError, ValueError):
    """A recording cannot be read (or not as the map asks)."""


@dataclass(frozen=True)
class Entry:
    """One message of a mapped topic, not yet decoded (`decode()` may raise on damaged bytes)."""

    topic: str
    log_time_ns: int
    type_name: str
    decode: Callable[[], Any]


@dataclass
class Recording:
    """What every reader reports: its format and library, the topics it lists up front
    (None where it lists none: an MCAP file without a summary), the span of its log times
    seen so far, and where damage stopped it (None: read to its end)."""

    path: Path
    format: str
    library: str
    topics: dict[str, str] | None = None
    first_log_ns: int | None = None
    last_log_ns: int | None = None
    damage: str | None = None
    read: Callable[[set[str]], Iterator[Entry]] = field(default=lambda topics: iter(()), repr=False)
    close: Callable[[], None] = field(default=lambda: None, repr=False)

    def entries(self, topics: set[str]) -> Iterator[Entry]:
        """The messages of `topics`, from the start (each call reads again)."""
        return self.read(topics)

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def saw(self, log_time_ns: int) -> None:
        self.first_log_ns = log_time_ns if self.first_log_ns is None else min(self.first_log_ns, log_time_ns)
        self.last_log_ns = log_time_ns if self.last_log_ns is None else max(self.last_log_ns, log_time_ns)


def open_recording(path: str | Path) -> Recording:
    """The reader for `path`: a .mcap file, a .db3 file, a ROS 1 .bag, or a rosbag2 folder."""
    path = Path(path)
    if not path.exists():
        raise RecordingError(f"{path}: no such recording")
    if path.is_dir():
        linked = sorted(entry.name for entry in path.iterdir() if entry.is_symlink())
        if linked:
            raise RecordingError(f"{path}: {linked[0]!r} is a link; a recording folder must hold its own files")
        storage = sorted(path.glob("*.mcap"), key=_split_index)
        if storage:
            return _mcap_recording(path, storage, "rosbag2 (mcap)")
        if not (path / "metadata.yaml").is_file():
            raise RecordingError(
                f"{path}: a folder with no .mcap files and no metadata.yaml is no rosbag2 recording; give the bag's storage file"
            )
        return _rosbags_recording(path, "rosbag2 (sqlite3)")
    if path.is_symlink():
        raise RecordingError(f"{path}: is a link; give the recording itself")
    suffix = path.suffix.lower()
    if suffix == ".mcap":
        return _mcap_recording(path, [path], "mcap")
    if suffix in (".db3", ".bag"):
        return _rosbags_recording(path, "rosbag2 (sqlite3)" if suffix == ".db3" else "rosbag1")
    raise RecordingError(f"{path}: not a recording this reads (.mcap, .db3, .bag, or a rosbag2 folder)")


def _split_index(path: Path) -> tuple[int, str]:
    """rosbag2 names its split files NAME_0.mcap, NAME_1.mcap, ...: in that order, not by text."""
    match = re.search(r"_(\d+)$", path.stem)
    return (int(match.group(1)) if match else -1, path.name)


def _library(name: str) -> str:
    return f"{name} {version(name)}"


# ---- rosbags: ROS 1 bags and sqlite3 rosbag2


def _rosbags_recording(path: Path, kind: str) -> Recording:
    reader = AnyReader([path])
    try:
        reader.open()
    except (AnyReaderError, OSError, sqlite3.Error, MemoryError) as err:
        raise RecordingError(f"{path}: cannot be read as a {kind} recording ({one_line(err)}); nothing was imported") from err
    topics = {topic: info.msgtype or "" for topic, info in reader.topics.items()}
    recording = Recording(path, kind, _library("rosbags"), topics, close=reader.close)
    if reader.message_count:
        recording.saw(reader.start_time)
        recording.saw(reader.end_time - 1)
    recording.read = lambda wanted: _rosbags_entries(reader, recording, wanted)
    return recording


def _rosbags_entries(reader: AnyReader, recording: Recording, topics: set[str]) -> Iterator[Entry]:
    connections = [c for c in reader.connections if c.topic in topics]
    count, last = 0, None
    try:
        if connections:
            for connection, log_time, raw in reader.messages(connections=connections):
                count, last = count + 1, log_time
                yield Entry(
                    connection.topic, log_time, connection.msgtype, lambda raw=raw, t=connection.msgtype: reader.deserialize(raw, t)
                )
    except (AnyReaderError, OSError, sqlite3.Error, EOFError, ValueError, MemoryError) as err:
        recording.damage = f"after {count} messages (log time {last} ns): {one_line(err)}"


# ---- MCAP, record by record


def _mcap_recording(path: Path, files: list[Path], kind: str) -> Recording:
    recording = Recording(path, kind, _library("mcap"))
    decoders = _Decoders()  # shared by every read: rosbags generates each type's deserialiser once
    recording.read = lambda wanted: _mcap_entries(files, recording, wanted, decoders)
    return recording


def _mcap_entries(files: list[Path], recording: Recording, topics: set[str], decoders: _Decoders) -> Iterator[Entry]:
    for file in files:
        size = file.stat().st_size
        with open(file, "rb") as stream:
            # Each chunk's CRC is checked as it is decompressed (`_decompressed`); the CRC of the
            # whole data section would only be checked at its end, which a cut file never reaches.
            reader = StreamReader(stream, emit_chunks=True, record_size_limit=MAX_RECORD_BYTES)
            try:
                for record in _records(reader):
                    if isinstance(record, Message):
                        recording.saw(record.log_time)
                        channel = decoders.channels.get(record.channel_id)
                        if channel is None:
                            raise McapError(f"message on channel {record.channel_id}, which no channel record announced")
                        if channel.topic in topics:
                            yield Entry(channel.topic, record.log_time, decoders.type_name(channel), decoders.decoder(channel, record.data))
                    else:
                        decoders.add(record)
            except (McapError, OSError, EOFError, ValueError, zstandard.ZstdError, RuntimeError, MemoryError) as err:
                where = f"{file.name}: " if len(files) > 1 else ""
                recording.damage = f"{where}at byte {stream.tell():,} of {size:,}: {one_line(err)}"
                return


def _records(reader: StreamReader) -> Iterator[Any]:
    for record in reader.records:
        if isinstance(record, Chunk):
            yield from breakup_chunk(_decompressed(record), validate_crc=True)
        else:
            yield record


def _decompressed(chunk: Chunk) -> Chunk:
    """The chunk with its records decompressed, within the bounds it declares."""
    size = chunk.uncompressed_size
    if size > MAX_CHUNK_BYTES:
        raise McapError(f"a chunk declares {size:,} bytes, more than {MAX_CHUNK_BYTES:,}")
    if chunk.compression == "zstd":
        declared = zstd_declared_size(bytes(chunk.data[:18]))
        if declared is not None and declared != size:
            raise McapError(f"a zstd chunk declares {declared:,} bytes in its frame and {size:,} in its record")
        data = zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=size)
    elif chunk.compression == "lz4":
        data = lz4.frame.LZ4FrameDecompressor().decompress(chunk.data, max_length=size)
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise McapError(f"chunk compression {chunk.compression!r} is not zstd, lz4 or none")
    if len(data) != size:
        raise McapError(f"a chunk decompressed to {len(data):,} bytes, not the {size:,} it declares")
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise McapError("a chunk fails its CRC")
    return Chunk(
        compression="",
        data=data,
        message_end_time=chunk.message_end_time,
        message_start_time=chunk.message_start_time,
        uncompressed_crc=0,
        uncompressed_size=size,
    )


class _Decoders:
    """The schemas and channels seen so far, and one decoder per channel (built on first use)."""

    def __init__(self) -> None:
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self._decoders: dict[int, Callable[[bytes], Any]] = {}
        self._store = get_typestore(Stores.EMPTY)
        self._protobuf = ProtobufDecoders()

    def add(self, record: Any) -> None:
        if isinstance(record, Schema):
            if len(record.data) > MAX_SCHEMA_BYTES:
                raise McapError(f"schema {record.name!r} holds {len(record.data):,} bytes")
            self.schemas[record.id] = record
        elif isinstance(record, Channel):
            if record.schema_id and record.schema_id not in self.schemas:
                raise McapError(f"channel {record.topic!r} names schema {record.schema_id}, which no schema record announced")
            self.channels[record.id] = record

    def type_name(self, channel: Channel) -> str:
        schema = self.schemas.get(channel.schema_id)
        return schema.name if schema is not None else ""

    def decoder(self, channel: Channel, data: bytes) -> Callable[[], Any]:
        """The decode of one message; the channel's decoder is made on the first call, so a
        schema that does not parse fails that call (a damaged message), not the reading."""

        def decode() -> Any:
            if channel.id not in self._decoders:
                self._decoders[channel.id] = self._make(channel)
            return self._decoders[channel.id](data)

        return decode

    def _make(self, channel: Channel) -> Callable[[bytes], Any]:
        schema = self.schemas.get(channel.schema_id)
        encoding = channel.message_encoding
        if encoding == "json":
            return _json
        if encoding == "protobuf" and schema is not None:
            decode = self._protobuf.decoder_for(encoding, schema)
            if decode is not None:
                return decode
        if encoding in ("cdr", "ros1") and schema is not None and schema.encoding in ("ros2msg", "ros2idl", "ros1msg"):
            self._register(schema)
            if encoding == "cdr":
                return lambda raw: self._store.deserialize_cdr(raw, schema.name)
            return lambda raw: self._store.deserialize_ros1(raw, schema.name)
        schema_encoding = schema.encoding if schema is not None else "none"
        raise RecordingError(
            f"topic {channel.topic!r}: message encoding {encoding!r} with schema encoding {schema_encoding!r} is not read "
            "(cdr and ros1 with their msg schemas, protobuf, json)"
        )

    def _register(self, schema: Schema) -> None:
        if schema.name in self._store.fielddefs:
            return
        text = schema.data.decode()
        types = get_types_from_idl(text) if schema.encoding == "ros2idl" else get_types_from_msg(text, schema.name)
        self._store.register(types)


def _json(data: bytes) -> Any:
    """A JSON message, bounded: Python's objects for a list of numbers take ~40x its text."""
    if len(data) > MAX_JSON_BYTES:
        raise ValueError(f"a JSON message of {len(data):,} bytes, more than {MAX_JSON_BYTES:,}")
    return json.loads(data)


def one_line(err: BaseException) -> str:
    """An error as one printable line: a library's message may hold newlines, or bytes of the
    recording (escape codes that would drive a terminal)."""
    text = " ".join(str(err).split()) or type(err).__name__
    text = "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)
    return f"{type(err).__name__}: {text}"[:300]
