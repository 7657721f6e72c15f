"""Read a session folder: attributes, per-sensor frames, stamps and counters.

Frames stay on disk as a zarr array (read a slice to load it); stamps and
counters are small and are loaded as numpy. Time in seconds is counted from the
session's start (`clock.start_monotonic_ns`), the same seconds the Rerun
timeline shows and `saeda label` takes.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import zarr

from saeda_collect.bounded_codecs import UnboundedCodecError, use_bounded_codecs
from saeda_collect.errors import SessionError
from saeda_collect.session import layout
from saeda_collect.session.confined import refuse_links
from saeda_collect.session.view import SessionView
from saeda_collect.validation import check_schema_version, validate


def open_session_group(path: Path, *, writable: bool) -> zarr.Group:
    """The session's root group; a folder holding a link, or metadata zarr cannot read
    (broken JSON, wrong fields), is a SessionError naming the folder. Its arrays decode
    through the bounded codecs only."""
    refuse_links(path)
    use_bounded_codecs()
    try:
        return zarr.open_group(zarr.storage.LocalStore(path, read_only=not writable), mode="r+" if writable else "r")
    except (ValueError, TypeError, KeyError, OSError) as err:  # JSONDecodeError is a ValueError
        raise SessionError(f"{path}: its zarr.json cannot be read as a session ({type(err).__name__}: {err}); the folder is damaged") from err


MAX_SESSION_S = 7 * 24 * 3600  # a week: far beyond a lab capture, small enough to window


class Session(SessionView):
    """An open session folder (read only). `Session(path)` validates its attributes."""

    def __init__(self, path: str | Path, *, validate_attrs: bool = True) -> None:
        self.path = Path(path)
        if not (self.path / "zarr.json").is_file():
            raise SessionError(f"{self.path}: not a session folder (no zarr.json)")
        self.root = open_session_group(self.path, writable=False)
        self.attrs: dict[str, Any] = dict(self.root.attrs)
        if self.attrs.get("schema") != layout.SCHEMA_ID:
            raise SessionError(f"{self.path}: attribute schema is {self.attrs.get('schema')!r}, expected {layout.SCHEMA_ID!r}")
        check_schema_version("session", self.attrs.get("schema_version", "0"), str(self.path))
        if validate_attrs:
            validate(self.attrs, "session", str(self.path))
            self._check_clock()

    def _check_clock(self) -> None:
        """A clock spanning more than MAX_SESSION_S would make windowing and review run for ever."""
        clock = self.attrs["clock"]
        stop = clock.get("stop_monotonic_ns")
        span = None if stop is None else (stop - clock["start_monotonic_ns"]) / 1e9
        if span is not None and span > MAX_SESSION_S:
            raise SessionError(f"{self.path}: clock spans {span:.3g} s, more than a session can ({MAX_SESSION_S} s); the attributes are damaged")

    def array(self, sensor: str, name: str) -> zarr.Array:
        try:
            return self.root[f"{sensor}/{name}"]
        except KeyError as err:
            raise SessionError(f"{self.path}: sensor {sensor!r} has no array {name!r}") from err
        except UnboundedCodecError as err:
            raise SessionError(f"{self.path}: {sensor}/{name}: {err}") from err
