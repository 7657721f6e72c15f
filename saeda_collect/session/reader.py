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
from saeda_collect.records.session import SessionRecord
from saeda_collect.session.confined import refuse_links
from saeda_collect.session.nodes import array_at
from saeda_collect.session.view import SessionView


def open_session_group(path: Path, *, writable: bool) -> zarr.Group:
    """The session's root group; a folder holding a link, or metadata zarr cannot read
    (broken JSON, wrong fields), is a SessionError naming the folder. Its arrays decode
    through the bounded codecs only."""
    refuse_links(path)
    use_bounded_codecs()
    try:
        return zarr.open_group(zarr.storage.LocalStore(path, read_only=not writable), mode="r+" if writable else "r")
    except (ValueError, TypeError, KeyError, OSError) as err:  # JSONDecodeError is a ValueError
        raise SessionError(
            f"{path}: its zarr.json cannot be read as a session ({type(err).__name__}: {err}); the folder is damaged"
        ) from err


MAX_SESSION_S = 7 * 24 * 3600  # a week: far beyond a lab capture, small enough to window


class Session(SessionView):
    """An open session folder (read only). `Session(path)` parses and checks its attributes."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not (self.path / "zarr.json").is_file():
            raise SessionError(f"{self.path}: not a session folder (no zarr.json)")
        self.root = open_session_group(self.path, writable=False)
        self.record = SessionRecord.from_json(dict(self.root.attrs), str(self.path), SessionError)
        self._check_clock()

    def _check_clock(self) -> None:
        """A clock spanning more than MAX_SESSION_S would make windowing and review run for ever."""
        span = self.record.clock.duration_s
        if span is not None and span > MAX_SESSION_S:
            raise SessionError(
                f"{self.path}: clock spans {span:.3g} s, more than a session can ({MAX_SESSION_S} s); the attributes are damaged"
            )

    def array(self, sensor: str, name: str) -> zarr.Array[Any]:
        try:
            return array_at(self.root, f"{sensor}/{name}")
        except KeyError as err:
            raise SessionError(f"{self.path}: sensor {sensor!r} has no array {name!r}") from err
        except UnboundedCodecError as err:
            raise SessionError(f"{self.path}: {sensor}/{name}: {err}") from err
