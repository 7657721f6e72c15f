"""Windows a version drops at block boundaries, said out loud.

A window that straddles the edge between time blocks of two splits is in no split
(splits.py): it never trains, validates or tests. `add`, `tag`, `diff` and `label set`
on a dataset say how many there are, and name the ones an annotator labelled, so a
label set on a dropped window is not mistaken for a change to the data.
"""

from __future__ import annotations

from dataclasses import dataclass

from saeda_collect.dataset import layout
from saeda_collect.dataset.reader import DatasetVersion

NAMED_AT_MOST = 10  # relabelled dropped windows listed by id; the rest are counted


@dataclass(frozen=True)
class DroppedWindows:
    total: int  # windows of the version
    dropped: tuple[tuple[str, int], ...]  # (session id, window id) in no split
    relabelled: tuple[tuple[str, int], ...]  # of those, windows an annotator labelled

    def line(self) -> str:
        """One line for the CLI."""
        share = f" ({len(self.dropped) / self.total:.0%})" if self.total else ""
        text = f"{len(self.dropped)} of {self.total} windows dropped at block boundaries{share}: in no split"
        if not self.relabelled:
            return text
        named = ", ".join(f"{sid} window {w}" for sid, w in self.relabelled[:NAMED_AT_MOST])
        more = f" and {len(self.relabelled) - NAMED_AT_MOST} more" if len(self.relabelled) > NAMED_AT_MOST else ""
        return f"{text}; relabelled among them: {named}{more}"


def dropped_windows(version: DatasetVersion) -> DroppedWindows:
    total, dropped, relabelled = 0, [], []
    for sid in version.sessions():
        overrides = version.labels(sid).overrides
        for window, split in zip(version.windows(sid), version.splits(sid), strict=True):
            total += 1
            if split == layout.DROPPED:
                dropped.append((sid, window.id))
                if window.id in overrides:
                    relabelled.append((sid, window.id))
    return DroppedWindows(total, tuple(dropped), tuple(relabelled))
