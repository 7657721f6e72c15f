"""Turn a killed session (status "recording") into a valid one (status "repaired").

The writer grows each array before it writes the chunk, and every file lands
whole or not at all (zarr's local store renames a temporary file into place), so
after a kill the arrays may claim more frames than their chunks hold, and the
three arrays of a sensor may hold different numbers of chunks. Repair keeps, per
sensor, the leading run of chunks present in all of frames, stamps and counter,
shrinks the arrays to exactly those frames (the writer grows them ahead of the
data), recounts the stats, and records how many frames it trimmed because only
some of their arrays had reached the disk. Frames still buffered in memory at the kill
(at most one chunk, one second, per sensor) were never on disk and cannot come back.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import zarr

from saeda_collect.errors import SessionError
from saeda_collect.records.session import SessionEvent, SessionRecord
from saeda_collect.session import layout
from saeda_collect.session.nodes import array_at, read_rows
from saeda_collect.session.reader import open_session_group
from saeda_collect.validation import validate


@dataclass(frozen=True)
class SensorRepair:
    sensor: str
    kept: int  # frames kept
    trimmed: int  # frames on disk in some of frames/stamps/counter but not all
    unwritten: int  # frames the arrays' shape claimed (grown ahead) that no chunk held

    def describe(self) -> str:
        return (
            f"kept {self.kept} frames, trimmed {self.trimmed} whose chunks were not in all three arrays "
            f"and {self.unwritten} that the arrays' shape counted but no chunk held"
        )


@dataclass(frozen=True)
class RepairReport:
    path: Path
    status_before: str
    sensors: tuple[SensorRepair, ...]

    @property
    def repaired(self) -> bool:
        return self.status_before == layout.STATUS_RECORDING


def chunk_file(array: zarr.Array[Any], array_dir: Path, index: int) -> Path:
    """The file that holds chunk `index` (along time) of `array`."""
    coords = (index,) + (0,) * (array.ndim - 1)
    return array_dir / array.metadata.encode_chunk_key(coords)


def chunks_on_disk(array: zarr.Array[Any], array_dir: Path) -> int:
    """How many chunks, from the first, are present without a hole."""
    n = 0
    while chunk_file(array, array_dir, n).is_file():
        n += 1
    return n


def frames_on_disk(array: zarr.Array[Any], array_dir: Path) -> int:
    """Frames of `array` its chunks hold, from the first without a hole; a last chunk
    shorter than the chunk length (written by close()) counts up to the array's shape,
    which close() set exactly. A killed capture's shape claims more (grown ahead)."""
    return min(chunks_on_disk(array, array_dir) * array.chunks[0], array.shape[0])


def sensor_frames_on_disk(root: zarr.Group, path: Path, sensor: str) -> int:
    """The frames of `sensor` on disk in all of frames, stamps and counter: what repair keeps."""
    return min(frames_on_disk(array_at(root, f"{sensor}/{name}"), path / sensor / name) for name in layout.ARRAYS)


def _remove_partial_files(path: Path) -> int:
    """Temporary files a kill left behind mid-write (never renamed into place)."""
    partial = list(path.rglob("*.partial"))
    for file in partial:
        file.unlink()
    return len(partial)


def _repair_sensor(root: zarr.Group, path: Path, sensor: str) -> SensorRepair:
    try:
        arrays = {name: array_at(root, f"{sensor}/{name}") for name in layout.ARRAYS}
    except KeyError as missing:
        raise SessionError(f"{path}: sensor {sensor!r} has no array {missing.args[0]!r}; the session cannot be repaired") from missing
    present = [frames_on_disk(a, path / sensor / name) for name, a in arrays.items()]
    kept, claimed = min(present), max(a.shape[0] for a in arrays.values())
    for array in arrays.values():
        if array.shape[0] != kept:
            array.resize((kept, *array.shape[1:]))  # also drops chunks beyond `kept`
    return SensorRepair(sensor, kept, max(present) - kept, claimed - max(present))


def _last_stamp(root: zarr.Group, sensors: list[str]) -> int | None:
    stamps = [array_at(root, f"{s}/{layout.STAMPS}") for s in sensors]
    last = [int(read_rows(a, -1)[0]) for a in stamps if a.shape[0]]
    return max(last) if last else None


def repair(path: str | Path) -> RepairReport:
    """Repair a session left in status "recording"; a finished session is left untouched."""
    path = Path(path)
    if not (path / "zarr.json").is_file():
        raise SessionError(f"{path}: not a session folder (no zarr.json)")
    root = open_session_group(path, writable=True)  # refuses links: resizing through one truncated another session
    record = SessionRecord.from_json(dict(root.attrs), str(path), SessionError)
    status = record.status
    if status != layout.STATUS_RECORDING:
        return RepairReport(path, status, ())
    _remove_partial_files(path)
    sensors = sorted(record.sensors)
    done = tuple(_repair_sensor(root, path, s) for s in sensors)
    end_s = None
    last = _last_stamp(root, sensors)
    if last is not None:
        record = replace(record, clock=replace(record.clock, stop_monotonic_ns=last))
        end_s = (last - record.clock.start_monotonic_ns) / 1e9
    for fix in done:
        detail = f"{fix.describe()}; frames buffered in memory at the kill (at most 1 s) are lost"
        event = SessionEvent(
            sensor=fix.sensor, kind="repaired", t_s=end_s or 0.0, detail=detail, extra={"trimmed": fix.trimmed, "kept": fix.kept}
        )
        record = record.with_stats(fix.sensor, frames=fix.kept).with_event(event)
    attributes = replace(record, status=layout.STATUS_REPAIRED).to_json()
    validate(attributes, "session", str(path))
    root.attrs.put(attributes)
    return RepairReport(path, status, done)
