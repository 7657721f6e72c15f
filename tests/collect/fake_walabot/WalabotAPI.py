"""A fake of the vendor's `WalabotAPI` module (newer SDK), for tests only.

Names, signatures, constants, the `WalabotError(message, code, extended)`
exception and the return shapes follow the real ctypes wrapper: GetStatus()
-> (status, percent); GetRawImageSlice() -> (rasterImage, sizeX, sizeY,
sliceDepth, power) with rasterImage a nested list [sizeX][sizeY];
GetRawImage() -> (rasterImage, sizeX, sizeY, sizeZ, power) as [X][Y][Z].

Test switches (module globals; `reset()` restores them): UNPLUGGED,
LIBRARY_PRESENT, CALIBRATION_TRIGGERS, UNPLUG_AFTER_TRIGGERS, TRIGGER_DELAY_S,
SLOW_TRIGGERS (trigger numbers that take SLOW_DELAY_S), SIZE_OVERRIDE.
Every call is recorded in CALLS as (name, args, thread name).
"""

from __future__ import annotations

import threading
import time

PROF_SHORT_RANGE_IMAGING = 0x00010000
PROF_SENSOR = 0x00020000
PROF_SENSOR_NARROW = 0x00020001
PROF_TRACKER = 0x00030000
STATUS_CLEAN = 0
STATUS_INITIALIZED = 1
STATUS_CONNECTED = 2
STATUS_CONFIGURED = 3
STATUS_SCANNING = 4
STATUS_CALIBRATING = 5
STATUS_CALIBRATING_NO_MOVEMENT = 6
FILTER_TYPE_NONE = 0
FILTER_TYPE_DERIVATIVE = 1
FILTER_TYPE_MTI = 2

WALABOT_SUCCESS = 0
WALABOT_DD_ERR_USB_DEVICE_WENT_DOWN = 17
WALABOT_ERR_INVALID_PARAMETER = 18
WALABOT_INSTRUMENT_NOT_FOUND = 19
WALABOT_INVALID_PROFILE = 22
WALABOT_ERR_NO_IMAGE = 23
WALABOT_ERR_GENERAL = 24
_NAMES = {v: k for k, v in dict(globals()).items() if k.startswith("WALABOT")}


class WalabotError(Exception):
    """Walabot's specific exception: message, code and extended info, as in the real module."""

    def __init__(self, message, code, extended):
        super(Exception, self).__init__(message)
        self.code = code
        self.extended = extended


CALLS: list[tuple[str, tuple, str]] = []
_state: dict = {}


def reset():
    """Restore every switch and forget the device state and the recorded calls."""
    global UNPLUGGED, LIBRARY_PRESENT, CALIBRATION_TRIGGERS, UNPLUG_AFTER_TRIGGERS
    global TRIGGER_DELAY_S, SLOW_TRIGGERS, SLOW_DELAY_S, SIZE_OVERRIDE, VERSION, INSTRUMENTS
    UNPLUGGED = False
    LIBRARY_PRESENT = True
    CALIBRATION_TRIGGERS = 3
    UNPLUG_AFTER_TRIGGERS = None  # scan triggers after which the device "goes away"
    TRIGGER_DELAY_S = 0.0
    SLOW_TRIGGERS = set()
    SLOW_DELAY_S = 0.0
    SIZE_OVERRIDE = None  # force the sizes returned by the image getters
    VERSION = "fake-HW:1.2 SW:2.0.34"
    INSTRUMENTS = b"FAKE-0001"
    CALLS.clear()
    _state.clear()
    _state.update(
        loaded=False,
        initialized=False,
        connected=False,
        started=False,
        profile=None,
        arena={},
        threshold=35.0,
        filter=FILTER_TYPE_NONE,
        calibrating=0,
        triggers=0,
        image=False,
    )


reset()


def _record(name, *args):
    CALLS.append((name, args, threading.current_thread().name))


def _raise(code):
    raise WalabotError(_NAMES[code], code, 0)


def _require(*flags):
    if not _state["loaded"]:
        raise RuntimeError("WalabotAPI.Init() was not called")  # the real module fails on a None _wlbt
    for flag in flags:
        if not _state[flag]:
            _raise(WALABOT_ERR_GENERAL)


def _check_plugged():
    if UNPLUGGED:
        _state["connected"] = _state["started"] = False
        _raise(WALABOT_INSTRUMENT_NOT_FOUND)


def Init(libPath="/usr/lib/libWalabotAPI.so"):
    _record("Init", libPath)
    if not LIBRARY_PRESENT:
        raise ValueError("Could not load Walabot library at:", libPath)
    _state["loaded"] = True


def Initialize(configFilename="/etc/walabotsdk.conf"):
    _record("Initialize", configFilename)
    _require()
    _state["initialized"] = True


def Clean():
    _record("Clean")
    _require()
    _state["initialized"] = False


def GetInstrumentsList():
    _record("GetInstrumentsList")
    _require()
    return b"" if UNPLUGGED else INSTRUMENTS


def ConnectAny():
    _record("ConnectAny")
    _require()
    _check_plugged()
    _state["connected"] = True


def Disconnect():
    _record("Disconnect")
    _require()
    _state["connected"] = _state["started"] = False


def GetVersion():
    _record("GetVersion")
    _require("connected")
    return VERSION


def SetProfile(appProfile):
    _record("SetProfile", appProfile)
    _require("connected")
    if appProfile not in (PROF_SHORT_RANGE_IMAGING, PROF_SENSOR, PROF_SENSOR_NARROW, PROF_TRACKER):
        _raise(WALABOT_INVALID_PROFILE)
    _state["profile"] = appProfile


def _set_arena(axis, minValue, maxValue, resValue):
    _record(f"SetArena{axis}", minValue, maxValue, resValue)
    _require("connected")
    if resValue <= 0 or maxValue <= minValue:
        _raise(WALABOT_ERR_INVALID_PARAMETER)
    _state["arena"][axis] = (minValue, maxValue, resValue)


def SetArenaR(startInCm, endInCm, resInCm):
    _set_arena("R", startInCm, endInCm, resInCm)


def SetArenaTheta(minInDegrees, maxInDegrees, resInDegrees):
    _set_arena("Theta", minInDegrees, maxInDegrees, resInDegrees)


def SetArenaPhi(minInDegrees, maxInDegrees, resInDegrees):
    _set_arena("Phi", minInDegrees, maxInDegrees, resInDegrees)


def SetArenaX(minInCm, maxInCm, resInCm):
    _set_arena("X", minInCm, maxInCm, resInCm)


def SetArenaY(minInCm, maxInCm, resInCm):
    _set_arena("Y", minInCm, maxInCm, resInCm)


def SetArenaZ(startInCm, endInCm, resInCm):
    _set_arena("Z", startInCm, endInCm, resInCm)


def SetThreshold(threshold):
    _record("SetThreshold", threshold)
    _require("connected")
    _state["threshold"] = float(threshold)


def SetDynamicImageFilter(filterType):
    _record("SetDynamicImageFilter", filterType)
    _require("connected")
    if filterType not in (FILTER_TYPE_NONE, FILTER_TYPE_DERIVATIVE, FILTER_TYPE_MTI):
        _raise(WALABOT_ERR_INVALID_PARAMETER)
    _state["filter"] = filterType


def Start():
    _record("Start")
    _require("connected")
    _check_plugged()
    if _state["profile"] is None:
        _raise(WALABOT_INVALID_PROFILE)
    _state["started"] = True


def Stop():
    _record("Stop")
    _require()
    _state["started"] = False


def StartCalibration():
    _record("StartCalibration")
    _require("started")
    _state["calibrating"] = CALIBRATION_TRIGGERS


def GetStatus():
    _record("GetStatus")
    _require()
    if _state["calibrating"] > 0:
        return STATUS_CALIBRATING, 100.0 * (1 - _state["calibrating"] / max(CALIBRATION_TRIGGERS, 1))
    return (STATUS_SCANNING if _state["started"] else STATUS_CONNECTED), 0.0


def Trigger():
    _record("Trigger")
    _require()
    _check_plugged()
    _require("started")
    if _state["calibrating"] > 0:
        _state["calibrating"] -= 1
        return
    _state["triggers"] += 1
    n = _state["triggers"]
    delay = SLOW_DELAY_S if n in SLOW_TRIGGERS else TRIGGER_DELAY_S
    if delay:
        time.sleep(delay)
    if UNPLUG_AFTER_TRIGGERS is not None and n > UNPLUG_AFTER_TRIGGERS:
        globals()["UNPLUGGED"] = True
        _check_plugged()
    _state["image"] = True


def GetAdvancedParameter(paramName):
    _record("GetAdvancedParameter", paramName)
    _require("started")
    if paramName != "FrameRate":
        _raise(WALABOT_ERR_INVALID_PARAMETER)
    return 30.0


def _bins(axis):
    lo, hi, res = _state["arena"][axis]
    return int(round((hi - lo) / res)) + 1


def _axes():
    if _state["profile"] == PROF_SHORT_RANGE_IMAGING:
        return ("X", "Y", "Z")
    return ("Theta", "Phi", "R")


def pixel(i, j, k, trigger):
    """The value the fake puts at [i][j][k] of scan `trigger` (tests compare against it)."""
    return (7 * i + 3 * j + 5 * k + trigger) % 256


def _image_sizes(dims):
    sizes = SIZE_OVERRIDE or tuple(_bins(a) for a in _axes())
    return sizes[-dims:]


def GetRawImageSlice():
    _record("GetRawImageSlice")
    _require("started", "image")
    sx, sy = _image_sizes(2)
    t = _state["triggers"]
    raster = [[pixel(0, i, j, t) for j in range(sy)] for i in range(sx)]
    return raster, sx, sy, 42.0, 0.5


def GetRawImage():
    _record("GetRawImage")
    _require("started", "image")
    sx, sy, sz = _image_sizes(3)
    t = _state["triggers"]
    raster = [[[pixel(i, j, k, t) for k in range(sz)] for j in range(sy)] for i in range(sx)]
    return raster, sx, sy, sz, 0.5
