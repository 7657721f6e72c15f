"""One decoded message -> one sensor frame (numpy), with the message's own stamp.

Messages arrive decoded by the readers (rosbags objects, protobuf messages, JSON dicts);
each kind is read by its fields, never trusted: a declared width x height must fit the
data it comes with and stay under MAX_FRAME_BYTES.

- `sensor_msgs/PointCloud2`: a numpy dtype built from its PointFields (name, offset,
  datatype, count, itemsize `point_step`), rows `row_step` apart; the map's `field` is
  the frame, organised clouds keep their height x width.
- `sensor_msgs/Image` per REP 118 (`step` respected, `is_bigendian` honoured), and
  `foxglove.RawImage`: one-channel encodings only.
- `foxglove.PointCloud`: packed fields at `point_stride`; an unorganised cloud takes the
  map's `shape`.
- Anything else: the map's `field` is an array (a custom radar message), reshaped to the
  map's `shape`.

Depth is stored the way the HPS-3D stores it, so windows, review and the trainer treat an
imported lidar like the rig's: metres (float `x`/`y`/`z`/`range` fields, REP 118 `32FC1`)
become uint16 millimetres, and a value with no valid depth (NaN, <= 0, REP 118's 0 mm,
beyond 65.3 m) becomes the invalid code NO_DEPTH, >= the HPS-3D's INVALID_MIN. A map
that gives `units` or `invalid_min` keeps the values as they are.
"""

from __future__ import annotations

import base64
import functools
from dataclasses import dataclass
from typing import Any

import numpy as np

from saeda_collect.devices.hps3d.protocol import INVALID_MIN, INVALID_PIXEL
from saeda_collect.interop.importmap import SensorMap

MAX_FRAME_BYTES = 64 << 20  # one message's frame data; far above any lidar or radar frame
NO_DEPTH = INVALID_PIXEL
DEPTH_FIELDS = frozenset({"x", "y", "z", "range"})
UNKNOWN_UNITS = "unknown"
# sensor_msgs/PointField datatypes and foxglove.PackedElementField types -> numpy
POINTFIELD_TYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
PACKED_TYPES = {1: "u1", 2: "i1", 3: "u2", 4: "i2", 5: "u4", 6: "i4", 7: "f4", 8: "f8"}
# one-channel image encodings (REP 118 depth: 16UC1 mm, 32FC1 m)
IMAGE_ENCODINGS = {
    "mono8": "u1",
    "8UC1": "u1",
    "8SC1": "i1",
    "mono16": "u2",
    "16UC1": "u2",
    "16SC1": "i2",
    "32SC1": "i4",
    "32FC1": "f4",
    "64FC1": "f8",
}
DEPTH_MM, DEPTH_M = "16UC1", "32FC1"


class MessageError(ValueError):
    """One message cannot be a frame (its text names the field or value)."""


@dataclass(frozen=True)
class Decoded:
    frame: np.ndarray
    stamp_ns: int | None  # the message's own stamp (header.stamp / timestamp); None: it has none
    units: str
    invalid_min: int | None


def message_kind(type_name: str) -> str:
    """ "pointcloud2" | "image" | "points" | "array" for a message type name from a recording."""
    name = type_name.replace("/msg/", "/")
    return {
        "sensor_msgs/PointCloud2": "pointcloud2",
        "sensor_msgs/Image": "image",
        "foxglove.RawImage": "image",
        "foxglove_msgs/RawImage": "image",
        "foxglove.PointCloud": "points",
        "foxglove_msgs/PointCloud": "points",
    }.get(name, "array")


def decode(message: Any, kind: str, sensor: SensorMap) -> Decoded:
    """The frame of one message of `kind` (see message_kind) for `sensor`; MessageError says why not."""
    try:
        frame, depth = _READERS[kind](message, sensor)
    except (AttributeError, KeyError, TypeError) as err:
        raise MessageError(f"a field is missing or of the wrong type ({type(err).__name__}: {err})") from None
    return _stored(frame, depth, sensor, message_stamp_ns(message))


def _stored(frame: np.ndarray, depth: str | None, sensor: SensorMap, stamp: int | None) -> Decoded:
    """`frame` as the session stores it: depth in mm with invalid codes, or as it is (module docstring)."""
    if sensor.units is not None or sensor.invalid_min is not None or depth is None:
        # A view of the message's bytes is kept as it is (the writer copies it into its chunk).
        native = frame if frame.dtype.isnative else frame.astype(frame.dtype.newbyteorder("="))
        return Decoded(native, stamp, sensor.units or UNKNOWN_UNITS, sensor.invalid_min)
    if depth == "m":
        mm = np.multiply(frame, 1000, dtype=frame.dtype.newbyteorder("="))  # float32 holds any mm below 65300 exactly
        np.rint(mm, out=mm)
        mm[~((mm > 0) & (mm < INVALID_MIN))] = NO_DEPTH  # NaN compares False: invalid too
        stored = mm.astype(np.uint16)
    else:  # REP 118 millimetres: 0 is no depth; values in the invalid range cannot be told from codes
        stored = np.where((frame == 0) | (frame >= INVALID_MIN), NO_DEPTH, frame).astype(np.uint16)
    return Decoded(stored, stamp, "mm", INVALID_MIN)


def _get(message: Any, name: str) -> Any:
    return message[name] if isinstance(message, dict) else getattr(message, name)


def _int(message: Any, name: str) -> int:
    value = _get(message, name)
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise MessageError(f"field {name} is {value!r}, not a size")
    return int(value)


def _bytes(message: Any, name: str = "data") -> memoryview:
    """A message's byte array (rosbags: numpy uint8; protobuf: bytes; JSON: base64 text), bounded."""
    value = _get(message, name)
    if isinstance(value, str):
        if len(value) > MAX_FRAME_BYTES * 4 // 3 + 4:
            raise MessageError(f"field {name} holds {len(value)} characters of base64, more than a frame may ({MAX_FRAME_BYTES} bytes)")
        value = base64.b64decode(value, validate=True) if value else b""
    view = memoryview(np.ascontiguousarray(value) if isinstance(value, np.ndarray) else value).cast("B")
    if len(view) > MAX_FRAME_BYTES:
        raise MessageError(f"field {name} holds {len(view)} bytes, more than a frame may ({MAX_FRAME_BYTES})")
    return view


def _grid(data: memoryview, dtype: np.dtype, height: int, width: int, row_step: int, item_step: int) -> np.ndarray:
    """The (height, width) items of `dtype` laid out `row_step` bytes a row, `item_step` bytes an item,
    after checking that the declared layout fits `data`."""
    if width * height == 0:
        raise MessageError(f"an empty frame ({height} x {width})")
    if item_step < dtype.itemsize or row_step < width * item_step:
        raise MessageError(
            f"a row of {width} items of {item_step} bytes does not fit its step of {row_step} bytes (item size {dtype.itemsize})"
        )
    need = (height - 1) * row_step + (width - 1) * item_step + dtype.itemsize
    if need > len(data) or height * row_step > MAX_FRAME_BYTES:
        raise MessageError(f"{height} x {width} items {row_step} bytes a row need {need} bytes, the data holds {len(data)}")
    return np.ndarray((height, width), dtype=dtype, buffer=data, strides=(row_step, item_step))


def _pointcloud2(message: Any, sensor: SensorMap) -> tuple[np.ndarray, str | None]:
    order = ">" if _get(message, "is_bigendian") else "<"
    fields = tuple((_get(f, "name"), _int(f, "offset"), _int(f, "datatype"), _int(f, "count")) for f in _get(message, "fields"))
    dtype = _point_dtype(fields, "pointfield", order, _int(message, "point_step"))
    points = _grid(_bytes(message), dtype, _int(message, "height"), _int(message, "width"), _int(message, "row_step"), dtype.itemsize)
    return _field_frame(points, sensor, dtype)


def _points(message: Any, sensor: SensorMap) -> tuple[np.ndarray, str | None]:
    """foxglove.PointCloud: packed little-endian points, one after another."""
    fields = tuple((_get(f, "name"), _int(f, "offset"), _int(f, "type"), 1) for f in _get(message, "fields"))
    stride = _int(message, "point_stride")
    dtype = _point_dtype(fields, "packed", "<", stride)
    data = _bytes(message)
    count = len(data) // stride if stride else 0
    if sensor.shape is None or int(np.prod(sensor.shape)) != count:
        raise MessageError(
            f"an unorganised cloud of {count} points needs the map's shape to hold as many (shape {list(sensor.shape or [])})"
        )
    points = _grid(data, dtype, 1, count, count * stride, stride).reshape(sensor.shape)
    return _field_frame(points, sensor, dtype)


@functools.lru_cache(maxsize=64)  # a topic's clouds share their fields: built once, not per message
def _point_dtype(fields: tuple[tuple[Any, int, int, int], ...], table: str, order: str, itemsize: int) -> np.dtype:
    """The numpy dtype of one point: every field at its offset, `count` values each, `itemsize`
    bytes; `table` names the datatype numbering ("pointfield": ROS, "packed": foxglove)."""
    types = POINTFIELD_TYPES if table == "pointfield" else PACKED_TYPES
    try:
        formats = [
            (f"{order}{types[datatype]}", (count,)) if count > 1 else f"{order}{types[datatype]}" for _, _, datatype, count in fields
        ]
        return np.dtype(
            {
                "names": [str(name) for name, *_ in fields],
                "formats": formats,
                "offsets": [offset for _, offset, _, _ in fields],
                "itemsize": itemsize,
            }
        )
    except KeyError as err:
        raise MessageError(f"point field datatype {err.args[0]!r} is not one of {sorted(types)}") from None
    except (ValueError, TypeError) as err:  # overlapping or repeated fields, offsets beyond the point
        raise MessageError(f"point fields {[f[:3] for f in fields]!r} do not fit a point of {itemsize} bytes ({err})") from None


def _field_frame(points: np.ndarray, sensor: SensorMap, dtype: np.dtype) -> tuple[np.ndarray, str | None]:
    if sensor.field is None or sensor.field not in dtype.names:
        raise MessageError(f"the map's field {sensor.field!r} is not one of the cloud's fields {list(dtype.names)!r}")
    if dtype[sensor.field].shape:
        raise MessageError(f"field {sensor.field!r} holds {dtype[sensor.field].shape[0]} values a point; a frame needs one")
    frame = points[sensor.field]
    return frame, ("m" if sensor.field in DEPTH_FIELDS and frame.dtype.kind == "f" else None)


def _image(message: Any, sensor: SensorMap) -> tuple[np.ndarray, str | None]:
    encoding = _get(message, "encoding")
    if encoding not in IMAGE_ENCODINGS:
        raise MessageError(f"image encoding {encoding!r} is not one of the one-channel encodings {sorted(IMAGE_ENCODINGS)}")
    big = not isinstance(message, dict) and bool(getattr(message, "is_bigendian", False))
    dtype = np.dtype(f"{'>' if big else '<'}{IMAGE_ENCODINGS[encoding]}")
    frame = _grid(_bytes(message), dtype, _int(message, "height"), _int(message, "width"), _int(message, "step"), dtype.itemsize)
    if sensor.shape is not None:
        frame = _reshaped(frame, sensor.shape)
    return frame, {DEPTH_MM: "mm", DEPTH_M: "m"}.get(encoding)


def _array(message: Any, sensor: SensorMap) -> tuple[np.ndarray, str | None]:
    if sensor.field is None:
        raise MessageError("a message that is no point cloud or image needs the map's field: the array that is the frame")
    value = _get(message, sensor.field)
    if isinstance(value, (bytes, memoryview, str)):
        frame = np.frombuffer(_bytes(message, sensor.field), dtype=sensor.dtype or "u1")
    elif isinstance(value, np.ndarray):
        frame = value
    else:  # a protobuf repeated field or a JSON list
        if len(value) * 8 > MAX_FRAME_BYTES:
            raise MessageError(f"field {sensor.field} holds {len(value)} values, more than a frame may")
        frame = np.asarray(value, dtype=sensor.dtype or "f4")
    if frame.nbytes > MAX_FRAME_BYTES or frame.dtype.kind not in "iuf" or frame.size == 0:
        raise MessageError(f"field {sensor.field} is no number array ({frame.dtype}, {frame.size} values)")
    return (_reshaped(frame, sensor.shape) if sensor.shape is not None else frame), None


def _reshaped(frame: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    if frame.size != int(np.prod(shape)):
        raise MessageError(f"{frame.size} values do not make a frame of the map's shape {list(shape)}")
    return np.ascontiguousarray(frame).reshape(shape)


_READERS = {"pointcloud2": _pointcloud2, "image": _image, "points": _points, "array": _array}


def message_stamp_ns(message: Any) -> int | None:
    """The message's own stamp in ns: ROS `header.stamp`, foxglove's `timestamp`; None where it has none."""
    for path in (("header", "stamp"), ("timestamp",)):
        value = message
        try:
            for name in path:
                value = _get(value, name)
        except (AttributeError, KeyError, TypeError):
            continue
        stamp = time_ns(value)
        if stamp is not None:
            return stamp
    return None


def time_ns(value: Any) -> int | None:
    """A time field in ns: ROS (sec, nanosec), protobuf Timestamp (seconds, nanos), foxglove JSON (sec, nsec)."""
    for sec, nsec in (("sec", "nanosec"), ("seconds", "nanos"), ("sec", "nsec")):
        try:
            return int(_get(value, sec)) * 1_000_000_000 + int(_get(value, nsec))
        except (AttributeError, KeyError, TypeError, ValueError):
            continue
    return None
