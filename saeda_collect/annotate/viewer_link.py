"""The annotator's link to a native Rerun viewer: what they selected, where the cursor
is, moving both, and showing new labels at once.

The viewer sends no events, but it answers questions (`rerun.experimental.ViewerClient`):
the time range dragged in its time panel is the blueprint's
`/time_panel/TimePanelBlueprint/time_selection` ({"min": ns, "max": ns}) beside its
`timeline`, and the cursor is in `get_state()`. `set_blueprint` replaces the whole
blueprint, so a move reads it, changes the time panel and writes it back. New labels
are logged again into the open recording over gRPC: the lanes and the label panel
update in place.
"""

from __future__ import annotations

import contextlib
import copy
from dataclasses import dataclass
from typing import Any, Protocol

from saeda_collect.errors import first_line
from saeda_collect.review import paths
from saeda_collect.review.cursor import read_cursor, shown_recording
from saeda_collect.review.viewer import ViewerError

TIME_PANEL = "/time_panel"
TIME_PANEL_ARCHETYPE = "TimePanelBlueprint"


@dataclass(frozen=True)
class TimeRange:
    """Seconds from session start on the `session_time` timeline."""

    start_s: float
    end_s: float


class ViewerLink(Protocol):
    """What the annotation asks of a viewer (RerunViewerLink; tests may script one)."""

    def selection(self) -> TimeRange | None:
        """The dragged range on session_time, None where nothing is selected; ViewerError
        where it lies on another timeline or the viewer is gone."""
        ...

    def cursor_s(self) -> float:
        """The time cursor on session_time; ViewerError where it has none or is on another timeline."""
        ...

    def show(self, span: TimeRange | None, cursor_s: float) -> None:
        """Select `span` (None: clear the selection) and put the cursor at `cursor_s`, paused."""
        ...

    def send(self, log: Any) -> None:
        """Run `log(rec)` on a recording stream into the shown recording, and flush it."""
        ...


class RerunViewerLink:
    """A ViewerLink to the native viewer at `url` showing the review recording `session_id`."""

    def __init__(self, client: Any, url: str, session_id: str) -> None:
        import rerun as rr

        self.client, self.url, self.session_id = client, url, session_id
        self.rec = rr.RecordingStream(paths.APP_ID, recording_id=session_id)
        self.rec.connect_grpc(url=url)

    def selection(self) -> TimeRange | None:
        panel = self._time_panel(self._ask(lambda: self.client.get_blueprint(of="recording")).blueprint)
        chosen = panel.get("time_selection")
        if not chosen:
            return None
        timeline = panel.get("timeline") or self._current_timeline()
        if timeline != paths.TIMELINE:
            raise ViewerError(
                f"the time selection is on timeline {timeline!r}, not {paths.TIMELINE!r}; pick {paths.TIMELINE} in the time panel and select again"
            )
        return TimeRange(chosen["min"] / 1e9, chosen["max"] / 1e9)

    def cursor_s(self) -> float:
        return read_cursor(self._ask(self.client.get_state), self.url).t_s

    def show(self, span: TimeRange | None, cursor_s: float) -> None:
        blueprint = copy.deepcopy(self._ask(lambda: self.client.get_blueprint(of="recording")).blueprint)
        panel = blueprint.setdefault(TIME_PANEL, {}).setdefault(TIME_PANEL_ARCHETYPE, {})
        panel["timeline"] = paths.TIMELINE
        if span is None:
            panel.pop("time_selection", None)
        else:
            panel["time_selection"] = {"min": round(span.start_s * 1e9), "max": round(span.end_s * 1e9)}
        self._ask(lambda: self.client.set_blueprint(blueprint, of="recording"))
        self._ask(lambda: self.client.set_time(paths.TIMELINE, duration=cursor_s, play_state="paused"))

    def send(self, log: Any) -> None:
        try:
            log(self.rec)
            self.rec.flush()
        except RuntimeError as err:
            raise ViewerError(
                f"the Rerun viewer at {self.url} is gone ({first_line(err)}); start it again and rerun `saeda annotate`"
            ) from err

    def close(self) -> None:
        with contextlib.suppress(RuntimeError):  # closing a dead connection only repeats the error
            self.rec.disconnect()

    def _time_panel(self, blueprint: dict[str, Any]) -> dict[str, Any]:
        return blueprint.get(TIME_PANEL, {}).get(TIME_PANEL_ARCHETYPE, {})

    def _current_timeline(self) -> str | None:
        return shown_recording(self._ask(self.client.get_state), self.url).current_timeline

    def _ask(self, call: Any) -> Any:
        try:
            return call()
        except (OSError, RuntimeError, ValueError) as err:
            raise ViewerError(
                f"the Rerun viewer at {self.url} does not answer ({first_line(err)}); start it again and rerun `saeda annotate`"
            ) from err
