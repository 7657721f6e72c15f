"""What an import checks per sensor, and the one-line warnings it keeps in the session's stats.

A frame is stored only where a session can hold it: its stamp after the previous one
(verify wants strictly increasing stamps), and its shape, dtype and meaning those of the
sensor's first frame. Frames failing either are skipped and counted, the first of each
kind described. After the last frame the mean rate is compared with the map's nominal
one: windows count coverage against the nominal rate and mark a window low quality
below `DEFAULT_MIN_COVERAGE` (0.9), so a rate more than RATE_TOLERANCE off means every
window is low quality (too slow) or the map's rate is wrong (too fast).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from saeda_collect.interop.messages import Decoded
from saeda_collect.windows import DEFAULT_MIN_COVERAGE

RATE_TOLERANCE = 1.0 - DEFAULT_MIN_COVERAGE
SKIP_REASONS = {
    "stamp": "their stamp went back or repeated",
    "layout": "their frame's shape, dtype or units differ from the first frame's",
    "damaged": "they do not decode or hold no frame",
}


@dataclass(frozen=True)
class Layout:
    """What every frame of one sensor shares."""

    shape: tuple[int, ...]
    dtype: str
    units: str
    invalid_min: int | None

    @classmethod
    def of(cls, decoded: Decoded) -> Layout:
        return cls(tuple(decoded.frame.shape), str(decoded.frame.dtype), decoded.units, decoded.invalid_min)


@dataclass
class SensorChecks:
    """The checks of one sensor's frames, in the order the recording holds them."""

    sensor: str
    topic: str
    nominal_fps: float
    layout: Layout
    messages: int = 0  # read from the topic, stored or not
    stored: int = 0
    first_stamp: int | None = None
    last_stamp: int | None = None
    skipped: dict[str, list] = field(default_factory=dict)  # reason -> [count, first one described]

    def admit(self, index: int, decoded: Decoded, stamp_ns: int) -> bool:
        """Whether message `index`'s frame, stamped `stamp_ns`, can be stored (else it is counted)."""
        layout = Layout.of(decoded)
        if layout != self.layout:
            self.skip(
                "layout",
                f"message {index}: {list(layout.shape)} {layout.dtype} {layout.units}, "
                f"not {list(self.layout.shape)} {self.layout.dtype} {self.layout.units}",
            )
            return False
        if self.last_stamp is not None and stamp_ns <= self.last_stamp:
            self.skip("stamp", f"message {index} at {stamp_ns} ns after {self.last_stamp} ns")
            return False
        self.first_stamp = stamp_ns if self.first_stamp is None else self.first_stamp
        self.last_stamp = stamp_ns
        self.stored += 1
        return True

    def skip(self, reason: str, detail: str) -> None:
        entry = self.skipped.setdefault(reason, [0, detail])
        entry[0] += 1

    def measured_fps(self) -> float | None:
        if self.stored < 2 or self.first_stamp is None or self.last_stamp is None:
            return None
        return (self.stored - 1) / ((self.last_stamp - self.first_stamp) / 1e9)

    def warnings(self) -> list[str]:
        """One line per kind of problem found (empty: none)."""
        where = f"{self.sensor} ({self.topic!r})"
        lines = [
            f"{where}: {count} of {self.messages} messages skipped, {SKIP_REASONS[reason]} (first: {detail})"
            for reason, (count, detail) in self.skipped.items()
        ]
        fps = self.measured_fps()
        if fps is not None and abs(fps / self.nominal_fps - 1.0) > RATE_TOLERANCE:
            lines.append(
                f"{where}: {fps:.3g} frames/s measured from the stamps, the map's nominal rate is {self.nominal_fps:g}; "
                f"more than {RATE_TOLERANCE:.0%} off, windows' coverage is counted against the nominal rate"
            )
        return lines
