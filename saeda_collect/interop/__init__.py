"""Recordings from other rigs: ROS 1 / ROS 2 bags and MCAP in (`importer.import_recording`),
MCAP out (`exporter.export_session`).

Its readers and writers come with the `ros` extra (rosbags, mcap, mcap-protobuf-support,
foxglove-schemas-protobuf); this module imports none of them, so that a command can name
the extra where they are missing.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from saeda_collect.errors import ConfigError

EXTRA = "ros"
EXTRA_PACKAGES = frozenset({"rosbags", "mcap", "mcap_protobuf", "foxglove_schemas_protobuf", "google", "lz4", "zstandard"})


@contextlib.contextmanager
def needs_ros_extra(command: str) -> Iterator[None]:
    """Run the body; a missing package of the extra becomes one line naming it."""
    try:
        yield
    except ModuleNotFoundError as err:
        package = (err.name or "").split(".")[0]
        if package not in EXTRA_PACKAGES:
            raise
        raise ConfigError(f"saeda {command} needs the {EXTRA} extra ({package} is not installed): pip install 'saeda[{EXTRA}]'") from err
