"""Entity paths and timeline names of a review recording (the viewer, the blueprint and tests share them).

<sensor>/image          radar power (colormapped Image) or lidar depth (DepthImage, mm)
pairing/offset_ms       per radar frame: partner time - own time (NaN where unpaired)
pairing/status          per radar frame: which lidar frame it pairs with, or "unpaired"
pairing/unpaired        state lane: on while frames have no partner within the slop
windows/lane<k>         state lanes: window "w<id> <label>" from its start to its end
windows/current         the window(s) under the cursor, with label and quality
windows/table           every window with its label history (static)
stats/<sensor>/fps      frames per second, per 1 s bin of arrival stamps
stats/<sensor>/device_drops   cumulative frames the device counter says were lost
gaps/<sensor>           state lane: on during each recorded gap
events/<sensor>         text log markers: unplug, reconnect, ...
session/summary         session, origin, capture totals (static)
suggested/segments      state lane: the suggested segments between changes of surface
annotate/pad            the label pad: keys, status, the last changes (static, logged again per key)
"""

from __future__ import annotations

TIMELINE = "session_time"  # duration timeline, seconds from session start
APP_ID = "saeda_review"

PAIR_OFFSET = "pairing/offset_ms"
PAIR_STATUS = "pairing/status"
PAIR_UNPAIRED = "pairing/unpaired"
WINDOWS = "windows"
WINDOWS_CURRENT = "windows/current"
WINDOWS_TABLE = "windows/table"
SUMMARY = "session/summary"
SUGGESTED_SEGMENTS = "suggested/segments"
PAD = "annotate/pad"


def frame_timeline(sensor: str) -> str:
    """Sequence timeline of a sensor's frame index."""
    return f"{sensor}_frame"


def image(sensor: str) -> str:
    return f"{sensor}/image"


def window_lane(lane: int) -> str:
    return f"{WINDOWS}/lane{lane}"


def fps(sensor: str) -> str:
    return f"stats/{sensor}/fps"


def device_drops(sensor: str) -> str:
    return f"stats/{sensor}/device_drops"


def gaps(sensor: str) -> str:
    return f"gaps/{sensor}"


def events(sensor: str) -> str:
    return f"events/{sensor}"
