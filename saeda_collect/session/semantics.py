"""How to read a sensor's frame values: modality, units, dtype and invalid codes.

Sessions record them per sensor (SensorInfo, session schema 1.1), so readers
need not guess from driver or sensor names. For sessions written before, and
for sensors whose driver declared nothing, they are derived from the rig config
the session stores: driver "hps3d" (or modality "lidar") is lidar depth in mm
with the HPS-3D's invalid codes; driver "walabot" (or modality "radar") is radar
power with none; any other sensor is its rig modality, or else its name, in
unknown units with no invalid codes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from saeda_collect.devices.hps3d.protocol import INVALID_MIN as HPS3D_INVALID_MIN
from saeda_collect.errors import SessionError

UNKNOWN_UNITS = "unknown"
_DRIVER_MODALITY = {"hps3d": "lidar", "walabot": "radar"}
# modality -> (units, invalid_min) of the devices this toolkit drives, for sessions that did not record them
_DERIVED = {"lidar": ("mm", HPS3D_INVALID_MIN), "radar": ("power", None)}


@dataclass(frozen=True)
class SensorSemantics:
    """What one sensor's frames hold: values >= `invalid_min` are invalid codes (None: none are)."""

    modality: str
    units: str
    dtype: str
    invalid_min: int | None


def sensor_semantics(session_attrs: dict[str, Any], sensor: str) -> SensorSemantics:
    """The semantics of `sensor` in a session's attributes: as recorded, else derived (module docstring)."""
    info = session_attrs.get("sensors", {}).get(sensor)
    if info is None:
        known = ", ".join(sorted(session_attrs.get("sensors", {}))) or "none"
        raise SessionError(f"session {session_attrs.get('session_id')}: no sensor {sensor!r}; sensors: {known}")
    if "modality" in info:
        return SensorSemantics(info["modality"], info["units"], info["dtype"], info["invalid_min"])
    rig = session_attrs.get("rig", {}).get("sensors", {}).get(sensor, {})
    modality = _DRIVER_MODALITY.get(rig.get("driver"), rig.get("modality", sensor))
    units, invalid_min = _DERIVED.get(modality, (UNKNOWN_UNITS, None))
    return SensorSemantics(modality, units, info["dtype"], invalid_min)
