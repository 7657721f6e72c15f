"""Vayyar Walabot imaging radar over the vendor's `WalabotAPI` module.

The SDK is not thread-safe, so one dedicated worker thread owns the device and
makes every SDK call: open/start/stop/close are marshalled to it and wait for
the answer, and while streaming it runs the Trigger + GetRawImage* loop and
hands Frames to `frames()` through a bounded queue. Each frame is stamped with
`time.monotonic_ns()` right after Trigger() returns ("after_trigger"); the
counter is this sensor's trigger count (kept across reopen). The device has no
frame counter, so a drop is a missed frame slot: an inter-frame interval of k
whole nominal periods (k >= 2) counts k - 1. Lateness under one period is host
scheduling jitter, not a lost frame.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass
from types import ModuleType
from typing import Any, TypeVar

import numpy as np

from saeda_collect.config import SensorConfig, check_arena
from saeda_collect.devices.base import Frame, Sensor, SensorInfo, StreamStats
from saeda_collect.devices.walabot import sdk as walabot_sdk
from saeda_collect.errors import ConfigError, DeviceError, DeviceNotFoundError, DeviceTimeoutError

log = logging.getLogger(__name__)
T = TypeVar("T")

PROFILES = {"sensor": "PROF_SENSOR", "sensor_narrow": "PROF_SENSOR_NARROW", "short_range_imaging": "PROF_SHORT_RANGE_IMAGING"}
FILTERS = {"none": "FILTER_TYPE_NONE", "derivative": "FILTER_TYPE_DERIVATIVE", "mti": "FILTER_TYPE_MTI"}
IMAGE_GETTERS = {"slice": "GetRawImageSlice", "3d": "GetRawImage"}
SPHERICAL = (("r", "SetArenaR"), ("theta", "SetArenaTheta"), ("phi", "SetArenaPhi"))
CARTESIAN = (("x", "SetArenaX"), ("y", "SetArenaY"), ("z", "SetArenaZ"))
DEFAULT_THRESHOLD = 15.0
DEFAULT_TIMEOUT_S = 5.0
CALIBRATION_TIMEOUT_S = 60.0
QUEUE_SIZE = 64  # ~8 s at 8 FPS: a slow consumer stalls the trigger loop (and shows as drops) before memory grows
_POLL_S = 0.05
_END = object()


@dataclass(frozen=True)
class WalabotOptions:
    """The rig TOML options of one Walabot sensor, checked."""

    profile: str
    arena: dict[str, list[float]]
    threshold: float
    filter: str
    image: str
    fps: float
    timeout_s: float
    shape: tuple[int, ...]

    @classmethod
    def from_config(cls, config: SensorConfig) -> WalabotOptions:
        where = f"sensors.{config.name}"
        profile = _choice(config, "profile", "sensor", PROFILES)
        arena = check_arena(dict(config.get("arena", {})), profile, where)
        return cls(
            profile=profile,
            arena=arena,
            threshold=float(config.get("threshold", DEFAULT_THRESHOLD)),
            filter=_choice(config, "filter", "none", FILTERS),
            image=_choice(config, "image", "slice", IMAGE_GETTERS),
            fps=float(config.fps),
            timeout_s=float(config.get("timeout_s", DEFAULT_TIMEOUT_S)),
            shape=tuple(config.frame_shape()),
        )


def _choice(config: SensorConfig, key: str, default: str, allowed: dict[str, str]) -> str:
    value = config.get(key, default)
    if value not in allowed:
        raise ConfigError(f"sensors.{config.name}.{key}: {value!r} is not one of {sorted(allowed)}")
    return value


class _Worker:
    """One daemon thread that runs submitted callables in order (daemon: a hung SDK call must not block exit)."""

    def __init__(self, name: str) -> None:
        self._jobs: queue.Queue[tuple[Callable[[], Any], Future] | None] = queue.Queue()
        self.thread = threading.Thread(target=self._run, name=name, daemon=True)
        self.thread.start()

    def submit(self, fn: Callable[[], T]) -> Future:
        future: Future = Future()
        self._jobs.put((fn, future))
        return future

    def call(self, fn: Callable[[], T], timeout_s: float) -> T:
        try:
            return self.submit(fn).result(timeout=timeout_s)
        except FutureTimeout as err:
            raise DeviceTimeoutError(
                f"Walabot: the device thread did not answer within {timeout_s:.0f} s; unplug and replug the Walabot"
            ) from err

    def shutdown(self) -> None:
        self._jobs.put(None)

    def _run(self) -> None:
        while (job := self._jobs.get()) is not None:
            fn, future = job
            if future.set_running_or_notify_cancel():
                try:
                    future.set_result(fn())
                except BaseException as err:  # handed to the caller, which re-raises it
                    future.set_exception(err)


class WalabotSensor(Sensor):
    """Walabot radar frames: uint8 power images shaped like `config.frame_shape()`."""

    def __init__(self, config: SensorConfig) -> None:
        super().__init__(config)
        self.options = WalabotOptions.from_config(config)
        self._worker: _Worker | None = None
        self._sdk: ModuleType | None = None
        self._flags: set[str] = set()  # SDK steps taken that teardown must undo: initialized, connected, started
        self._stop = threading.Event()
        self._frames: queue.Queue[Any] = queue.Queue(maxsize=QUEUE_SIZE)
        self._stream: Future | None = None
        self._triggers = 0
        self._drops = 0
        self._last_stamp: int | None = None
        self._serial = "unknown"
        self._firmware = "unknown"

    # --- life cycle (caller's thread) -------------------------------------------------
    def open(self) -> None:
        """Load the SDK, connect and configure (does nothing if already open)."""
        if self._worker is not None:
            return
        self._worker = _Worker(f"walabot-{self.config.name}")
        try:
            self._worker.call(self._dev_open, self._answer_s(CALIBRATION_TIMEOUT_S))
        except BaseException:
            self._release()
            raise

    def start(self) -> None:
        """Start scanning, calibrate, then stream in the device thread."""
        if self._worker is None:
            raise DeviceError(f"sensors.{self.config.name}: Walabot start() before open(); call open() first")
        if self._stream is not None and not self._stream.done():
            return
        self._stop.clear()
        self._frames = queue.Queue(maxsize=QUEUE_SIZE)
        self._last_stamp = None
        self._worker.call(self._dev_start, self._answer_s(CALIBRATION_TIMEOUT_S))
        self._stream = self._worker.submit(self._dev_stream)

    def frames(self) -> Iterator[Frame]:
        """Yield frames until stop(); raise the device's error (DeviceNotFoundError on unplug)."""
        if self._stream is None:
            raise DeviceError(f"sensors.{self.config.name}: Walabot frames() before start(); call open() and start() first")
        frames = self._frames
        deadline = time.monotonic() + self.options.timeout_s
        while True:
            try:
                item = frames.get(timeout=_POLL_S)
            except queue.Empty as err:
                if self._stop.is_set() and (self._stream is None or self._stream.done()):
                    return
                if time.monotonic() > deadline:
                    raise DeviceTimeoutError(
                        f"sensors.{self.config.name}: no Walabot frame for {self.options.timeout_s} s (timeout_s); check the USB cable"
                    ) from err
                continue
            if item is _END:
                return
            if isinstance(item, BaseException):
                raise item
            deadline = time.monotonic() + self.options.timeout_s
            yield item

    def stop(self) -> None:
        """End streaming (callable from any thread); waits for the device thread to stop scanning."""
        self._stop.set()
        stream = self._stream
        if stream is not None and threading.current_thread() is not getattr(self._worker, "thread", None):
            try:
                stream.result(timeout=self._answer_s(self.options.timeout_s))
            except FutureTimeout as err:
                raise DeviceTimeoutError(
                    f"sensors.{self.config.name}: the Walabot did not stop within {self._answer_s(self.options.timeout_s):.0f} s"
                ) from err

    def close(self) -> None:
        """Stop, Disconnect and Clean; safe to call twice, and open() works again after it."""
        if self._worker is None:
            return
        try:
            self.stop()
            self._worker.call(self._dev_teardown, self._answer_s(self.options.timeout_s))
        finally:
            self._release()

    def info(self) -> SensorInfo:
        return SensorInfo(
            model="Walabot",
            serial=self._serial,
            firmware=self._firmware,
            shape=self.options.shape,
            dtype="uint8",
            fps=self.options.fps,
            stamp_point="after_trigger",
            modality="radar",
            units="power",
            invalid_min=None,
        )

    def stats(self) -> StreamStats:
        return StreamStats(device_drops=self._drops)

    def _release(self) -> None:
        if self._worker is not None:
            self._worker.shutdown()
        self._worker = None
        self._stream = None

    def _answer_s(self, work_s: float) -> float:
        """How long to wait for the device thread: the work, one frame period and a margin."""
        return work_s + 1.0 / self.options.fps + 5.0

    # --- device thread only -----------------------------------------------------------
    def _call(self, step: str, *args: Any) -> Any:
        sdk = self._sdk
        assert sdk is not None
        fn = getattr(sdk, step, None)
        if fn is None:
            raise DeviceError(f"this Walabot SDK ({getattr(sdk, '__file__', '?')}) has no {step}(); install a newer Walabot SDK package")
        try:
            return fn(*args)
        except walabot_sdk.sdk_error_type(sdk) as err:
            raise walabot_sdk.translate(sdk, err, step) from err

    def _constant(self, name: str, option: str) -> Any:
        try:
            return getattr(self._sdk, name)
        except AttributeError as err:
            raise DeviceError(
                f"sensors.{self.config.name}.{option}: this Walabot SDK has no {name}; choose another {option} or update the SDK"
            ) from err

    def _dev_open(self) -> None:
        self._sdk = sdk = walabot_sdk.load_sdk()
        try:
            sdk.Init()
        except ValueError as err:  # the wrapper's way of saying libWalabotAPI.so is missing
            raise DeviceNotFoundError(f"Walabot library not found ({err.args[-1]}): install the Walabot SDK package") from err
        except OSError as err:  # ctypes could not load the library it found
            raise DeviceError(f"Walabot library failed to load: {err}; reinstall the Walabot SDK package") from err
        try:
            self._configure(sdk)
        except BaseException:
            self._dev_teardown()
            raise

    def _configure(self, sdk: ModuleType) -> None:
        opts = self.options
        if hasattr(sdk, "Initialize"):  # SDK 1.0.x has neither Initialize nor Clean
            self._flags.add("initialized")
            self._call("Initialize")
        self._serial = self._optional("GetInstrumentsList")
        self._call("ConnectAny")
        self._flags.add("connected")
        self._firmware = self._optional("GetVersion")
        self._call("SetProfile", self._constant(PROFILES[opts.profile], "profile"))
        for axis, setter in CARTESIAN if opts.profile == "short_range_imaging" else SPHERICAL:
            if axis in opts.arena:
                self._call(setter, *(float(v) for v in opts.arena[axis]))
        self._call("SetThreshold", opts.threshold)
        self._call("SetDynamicImageFilter", self._constant(FILTERS[opts.filter], "filter"))

    def _optional(self, step: str) -> str:
        """Identity strings some SDKs expose; 'unknown' where they do not."""
        try:
            value = self._call(step) if hasattr(self._sdk, step) else None
        except Exception as err:  # optional: an old library may even lack the C symbol (ctypes AttributeError)
            log.debug("Walabot %s unavailable: %s", step, err)
            value = None
        if isinstance(value, bytes):
            value = value.decode("ascii", "replace")
        value = (value or "").strip("\x00 \n")
        return value or "unknown"

    def _dev_start(self) -> None:
        sdk = self._sdk
        assert sdk is not None
        self._flags.add("started")
        self._call("Start")
        self._call("StartCalibration")
        deadline = time.monotonic() + CALIBRATION_TIMEOUT_S
        while self._call("GetStatus")[0] == sdk.STATUS_CALIBRATING:
            if time.monotonic() > deadline:
                raise DeviceTimeoutError(
                    f"sensors.{self.config.name}: Walabot calibration took over {CALIBRATION_TIMEOUT_S:.0f} s; keep the arena still and retry"
                )
            self._call("Trigger")

    def _dev_stream(self) -> None:
        period = 1.0 / self.options.fps
        due = time.monotonic()
        failed = False
        try:
            while not self._stop.is_set():
                wait = due - time.monotonic()
                if wait > 0 and self._stop.wait(wait):
                    break
                frame = self._grab()
                due = max(due + period, time.monotonic())
                self._count_drops(frame.stamp_ns, period)
                self._put(frame)
        except BaseException as err:
            failed = True
            self._put(err)
        finally:
            # After a failure the device is gone or unusable: release it all so close()+open() starts clean.
            if failed:
                self._dev_teardown()
            else:
                self._quiet_steps(("started", "Stop"))
            self._put(_END)

    def _grab(self) -> Frame:
        getter = IMAGE_GETTERS[self.options.image]
        self._call("Trigger")
        stamp = time.monotonic_ns()
        result = self._call(getter)
        ndim = len(self.options.shape)
        sizes = tuple(int(s) for s in result[1 : 1 + ndim])
        data = np.asarray(result[0], dtype=np.uint8)
        if sizes != self.options.shape or data.shape != self.options.shape:
            raise DeviceError(
                f"sensors.{self.config.name}: Walabot {getter} returned shape {sizes} (array {data.shape}) "
                f"but the rig's arena/shape gives {self.options.shape}; fix arena (bins = (max - min) / res + 1) or shape"
            )
        counter = self._triggers
        self._triggers += 1
        return Frame(data=data, stamp_ns=stamp, counter=counter)

    def _count_drops(self, stamp_ns: int, period_s: float) -> None:
        period_ns = period_s * 1e9
        if self._last_stamp is not None:
            self._drops += max(0, int((stamp_ns - self._last_stamp) // period_ns) - 1)
        self._last_stamp = stamp_ns

    def _put(self, item: Any) -> None:
        while True:
            try:
                self._frames.put(item, timeout=_POLL_S)
                return
            except queue.Full:
                if self._stop.is_set():
                    return  # nobody will read it: the stream is ending

    def _dev_teardown(self) -> None:
        self._quiet_steps(("started", "Stop"), ("connected", "Disconnect"), ("initialized", "Clean"))

    def _quiet_steps(self, *steps: tuple[str, str]) -> None:
        """Undo the SDK steps taken; errors are only logged (the device may already be gone)."""
        for flag, step in steps:
            if flag not in self._flags:
                continue
            self._flags.discard(flag)
            if hasattr(self._sdk, step):
                try:
                    self._call(step)
                except Exception as err:  # never let cleanup hide the error that caused it
                    log.debug("Walabot %s during cleanup: %s", step, err)
