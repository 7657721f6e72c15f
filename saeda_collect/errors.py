"""One root error type and specific subclasses.

Each also subclasses the builtin it resembles, so callers can catch either.
Messages name the file, field or value and say what to do; the CLI prints them
on one line and exits non-zero.
"""


class SaedaError(Exception):
    """Root of every error this toolkit raises on purpose."""


class ConfigError(SaedaError, ValueError):
    """A rig TOML or command option is invalid."""


class SchemaError(SaedaError, ValueError):
    """A document does not match its JSON Schema, or its schema version is unknown."""


class DeviceError(SaedaError, OSError):
    """A sensor could not be opened, configured or read."""


class DeviceNotFoundError(DeviceError):
    """The device (or its vendor SDK) is absent or unplugged."""


class DeviceTimeoutError(DeviceError, TimeoutError):
    """A device sent no data for longer than its configured timeout."""


class SessionError(SaedaError, ValueError):
    """A session folder is missing, incomplete or inconsistent."""


class DiskError(SaedaError, OSError):
    """The output folder is unwritable or too full."""


class LabelError(SaedaError, ValueError):
    """A label, window id, time range or label file row is invalid."""


class DatasetError(SaedaError, ValueError):
    """A dataset repository, version or pack is missing or inconsistent."""


class StorageTimeoutError(SaedaError, TimeoutError):
    """A dataset's storage gave no answer in time; its request may still be in flight.
    (Not a DatasetError: code that reads a failing codec as damaged data must not read this so.)"""


def first_line(err: BaseException) -> str:
    """The first non-blank line of an error's message (a library's may run to many), or its type's name."""
    return next((line.strip() for line in str(err).splitlines() if line.strip()), type(err).__name__)
