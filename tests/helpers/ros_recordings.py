"""Recordings of another rig, written with the readers' own libraries (no ROS): rosbags'
writer for ROS 2 bags (MCAP and sqlite3 storage), mcap's writers for plain MCAP.

The lidar is an organised PointCloud2 (x, y, z, intensity float32, point_step 16) whose z
holds the given millimetres as metres (invalid codes as NaN); the radar is a custom
message, `lab_msgs/msg/RadarImage`, whose float32 `energy` array is a flat frame. Header
stamps are exact multiples of the frame period from T0; log times lag them by LOG_DELAY_NS,
so a test can tell the two clocks apart. tools/bench_import.py writes its recordings here too.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from google.protobuf.timestamp_pb2 import Timestamp
from mcap.writer import Writer as McapWriter
from mcap_protobuf.writer import Writer as ProtobufWriter
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from saeda_collect.devices.hps3d.protocol import INVALID_MIN

RADAR_TYPE = "lab_msgs/msg/RadarImage"
RADAR_MSG = "std_msgs/Header header\nuint32 bins_phi\nuint32 bins_r\nfloat32[] energy\n"
T0 = 1_700_000_000_000_000_000
LOG_DELAY_NS = 3_000_000
LIDAR_FPS, RADAR_FPS = 17, 8
MAP_TOML = """task = "floor"
label = "tiles"
clock = "{clock}"
[sensors.lidar]
topic = "/lidar/points"
field = "z"
fps = 17
[sensors.radar]
topic = "/radar/image"
field = "energy"
shape = [{radar_shape}]
fps = 8
"""


def typestore():
    store = get_typestore(Stores.ROS2_HUMBLE)
    store.register(get_types_from_msg(RADAR_MSG, RADAR_TYPE))
    return store


def stamps(n: int, fps: float) -> np.ndarray:
    return T0 + (np.arange(n) * (1e9 / fps)).astype(np.int64)


def lidar_mm(n: int, seed: int = 0, shape: tuple[int, int] = (60, 160)) -> np.ndarray:
    """(n, 60, 160) uint16 depth in mm, some pixels the HPS-3D's invalid codes."""
    rng = np.random.default_rng(seed)
    mm = rng.integers(250, 4000, size=(n, *shape)).astype(np.uint16)
    mm[rng.random(mm.shape) < 0.05] = INVALID_MIN
    return mm


def radar_power(n: int, seed: int = 1, shape: tuple[int, ...] = (61, 96)) -> np.ndarray:
    return np.random.default_rng(seed).random((n, *shape), dtype=np.float32)


def _header(store, ns: int, frame: str):
    time = store.types["builtin_interfaces/msg/Time"](sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))
    header = store.types["std_msgs/msg/Header"]
    ros1 = "seq" in header.__dataclass_fields__  # ROS 1 headers count their messages
    return header(seq=0, stamp=time, frame_id=frame) if ros1 else header(stamp=time, frame_id=frame)


def pointcloud2(store, ns: int, mm: np.ndarray):
    """An organised cloud: x, y, z, intensity float32 per point, z the depth in metres (NaN: invalid)."""
    height, width = mm.shape
    points = np.zeros((height, width, 4), np.float32)
    z = (mm / np.float32(1000)).astype(np.float32)
    z[mm >= INVALID_MIN] = np.nan
    points[..., 2] = z
    points[..., 0] = np.arange(width, dtype=np.float32) / width
    points[..., 3] = 7.0
    field = store.types["sensor_msgs/msg/PointField"]
    fields = [field(name=name, offset=4 * i, datatype=7, count=1) for i, name in enumerate(("x", "y", "z", "intensity"))]
    return store.types["sensor_msgs/msg/PointCloud2"](
        header=_header(store, ns, "lidar"),
        height=height,
        width=width,
        fields=fields,
        is_bigendian=False,
        point_step=16,
        row_step=16 * width,
        data=points.reshape(-1).view(np.uint8),
        is_dense=False,
    )


def radar_image(store, ns: int, frame: np.ndarray):
    return store.types[RADAR_TYPE](
        header=_header(store, ns, "radar"), bins_phi=frame.shape[0], bins_r=frame.shape[-1], energy=frame.reshape(-1).astype(np.float32)
    )


def write_ros2_bag(path: Path, storage: str, lidar: np.ndarray, radar: np.ndarray) -> Path:
    """A rosbag2 folder (storage "mcap" or "sqlite3") of `lidar` mm frames at 17 Hz and
    `radar` frames at 8 Hz, header stamps from T0, logged LOG_DELAY_NS later."""
    store = typestore()
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    rows = [(int(t), "lidar", k) for k, t in enumerate(stamps(len(lidar), LIDAR_FPS))]
    rows += [(int(t), "radar", k) for k, t in enumerate(stamps(len(radar), RADAR_FPS))]
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        lidar_c = writer.add_connection("/lidar/points", "sensor_msgs/msg/PointCloud2", typestore=store)
        radar_c = writer.add_connection("/radar/image", RADAR_TYPE, typestore=store)
        for ns, sensor, k in sorted(rows):
            if sensor == "lidar":
                writer.write(
                    lidar_c, ns + LOG_DELAY_NS, store.serialize_cdr(pointcloud2(store, ns, lidar[k]), "sensor_msgs/msg/PointCloud2")
                )
            else:
                writer.write(radar_c, ns + LOG_DELAY_NS, store.serialize_cdr(radar_image(store, ns, radar[k]), RADAR_TYPE))
    return path


def storage_file(bag: Path) -> Path:
    """The one storage file (.mcap or .db3) of a rosbag2 folder."""
    (file,) = [p for p in bag.iterdir() if p.suffix in (".mcap", ".db3")]
    return file


def raw_image(ns: int, frame: np.ndarray, encoding: str) -> RawImage:
    return RawImage(
        timestamp=Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000),
        frame_id="cam",
        width=frame.shape[1],
        height=frame.shape[0],
        encoding=encoding,
        step=frame.shape[1] * frame.itemsize,
        data=frame.tobytes(),
    )


def write_protobuf_mcap(path: Path, depth_mm: np.ndarray, radar: np.ndarray) -> Path:
    """Plain MCAP (foxglove protobuf): REP 118 16UC1 depth (0 = no return) on /depth at 17 Hz,
    32FC1 radar on /radar at 8 Hz."""
    rows = [(int(t), "/depth", raw_image(int(t), depth_mm[k], "16UC1")) for k, t in enumerate(stamps(len(depth_mm), LIDAR_FPS))]
    rows += [(int(t), "/radar", raw_image(int(t), radar[k], "32FC1")) for k, t in enumerate(stamps(len(radar), RADAR_FPS))]
    with open(path, "wb") as stream, ProtobufWriter(stream) as writer:
        for ns, topic, message in sorted(rows, key=lambda r: r[0]):
            writer.write_message(topic, message, log_time=ns + LOG_DELAY_NS, publish_time=ns + LOG_DELAY_NS)
    return path


def write_json_mcap(path: Path, radar: np.ndarray, fps: float = RADAR_FPS, stamp_key: str = "timestamp") -> Path:
    """Plain MCAP with JSON messages: {"timestamp": {sec, nsec}, "power": [numbers]} on /radar
    (the stamp under `stamp_key`)."""
    with open(path, "wb") as stream:
        writer = McapWriter(stream)
        writer.start()
        channel = writer.register_channel(topic="/radar", message_encoding="json", schema_id=0)
        for k, ns in enumerate(stamps(len(radar), fps)):
            doc = {stamp_key: {"sec": int(ns // 10**9), "nsec": int(ns % 10**9)}, "power": radar[k].reshape(-1).tolist()}
            writer.add_message(channel, log_time=int(ns) + LOG_DELAY_NS, publish_time=int(ns), data=json.dumps(doc).encode())
        writer.finish()
    return path


def write_odd_bag(path: Path, lidar_stamps: list[int], lidar_widths: list[int], radar_stamps: list[int]) -> Path:
    """A sqlite3 bag whose lidar frame k is stamped lidar_stamps[k] and lidar_widths[k] wide
    (1 x width clouds, mm = k + 1), its radar 2 x 3 frames at radar_stamps; logged in order."""
    store = typestore()
    with Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        lidar_c = writer.add_connection("/lidar/points", "sensor_msgs/msg/PointCloud2", typestore=store)
        radar_c = writer.add_connection("/radar/image", RADAR_TYPE, typestore=store)
        for k, (ns, width) in enumerate(zip(lidar_stamps, lidar_widths, strict=True)):
            mm = np.full((1, width), k + 1, np.uint16)
            writer.write(lidar_c, T0 + k, store.serialize_cdr(pointcloud2(store, ns, mm), "sensor_msgs/msg/PointCloud2"))
        for k, ns in enumerate(radar_stamps):
            writer.write(radar_c, T0 + k, store.serialize_cdr(radar_image(store, ns, np.zeros((2, 3), np.float32)), RADAR_TYPE))
    return path


def write_lying_cloud_bag(path: Path, n: int = 20, liar: int = 5) -> Path:
    """A sqlite3 bag of n 4 x 8 clouds in which message `liar` declares 600 x 1600 points
    (the width x height its bytes cannot hold)."""
    store = typestore()
    with Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        connection = writer.add_connection("/lidar/points", "sensor_msgs/msg/PointCloud2", typestore=store)
        for k, ns in enumerate(stamps(n, LIDAR_FPS)):
            cloud = pointcloud2(store, int(ns), np.full((4, 8), 1000, np.uint16))
            if k == liar:
                cloud.height, cloud.width, cloud.row_step = 600, 1600, 16 * 1600
            writer.write(connection, int(ns), store.serialize_cdr(cloud, "sensor_msgs/msg/PointCloud2"))
    return path


def first_chunk_offset(data: bytes) -> int:
    """Where the first MCAP chunk record (opcode 0x06) starts: after the magic and the header."""
    pos = 8
    while data[pos] != 0x06:
        pos += 9 + int.from_bytes(data[pos + 1 : pos + 9], "little")
    return pos


def write_ros1_bag(path: Path, lidar: np.ndarray) -> Path:
    """A ROS 1 bag of `lidar` mm frames as organised PointCloud2 at 17 Hz (rosbags' ROS 1 writer)."""
    from rosbags.rosbag1 import Writer as Ros1Writer

    store = get_typestore(Stores.ROS1_NOETIC)
    with Ros1Writer(path) as writer:
        connection = writer.add_connection("/lidar/points", "sensor_msgs/msg/PointCloud2", typestore=store)
        for k, ns in enumerate(stamps(len(lidar), LIDAR_FPS)):
            writer.write(
                connection,
                int(ns) + LOG_DELAY_NS,
                store.serialize_ros1(pointcloud2(store, int(ns), lidar[k]), "sensor_msgs/msg/PointCloud2"),
            )
    return path
