"""Finding the vendor `WalabotAPI` module and turning its errors into ours.

The SDK is proprietary and never a dependency: it is imported only when a
Walabot driver opens, first as an ordinary module (pip-installed), then from
the folder the vendor's Linux package puts it in.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path
from types import ModuleType

from saeda_collect.errors import DeviceError, DeviceNotFoundError

MODULE_NAME = "WalabotAPI"
# Where the vendor's Linux package installs the Python wrapper (tests point this elsewhere).
SDK_SEARCH_PATH = Path("/usr/share/walabot/python")
USB_ID = "2c9c:1000"

# Error codes of the real module; looked up by name on the module when it has them.
INSTRUMENT_NOT_FOUND = 19  # WALABOT_INSTRUMENT_NOT_FOUND
USB_DEVICE_WENT_DOWN = 17  # WALABOT_DD_ERR_USB_DEVICE_WENT_DOWN

NOT_PLUGGED = f"Walabot not found (WALABOT_INSTRUMENT_NOT_FOUND): plug in the Walabot (USB {USB_ID}) and check its udev rule"


def load_sdk() -> ModuleType:
    """Import `WalabotAPI` (normal import, then SDK_SEARCH_PATH), or raise DeviceNotFoundError."""
    try:
        return importlib.import_module(MODULE_NAME)
    except ImportError:
        pass
    path = Path(SDK_SEARCH_PATH) / f"{MODULE_NAME}.py"
    if not path.is_file():
        raise DeviceNotFoundError(
            f"Walabot SDK not found: no Python module {MODULE_NAME!r} on sys.path or in {SDK_SEARCH_PATH}; "
            "install the Walabot SDK package (it installs WalabotAPI at /usr/share/walabot/python/)"
        )
    spec = importlib.util.spec_from_file_location(MODULE_NAME, path)
    assert spec is not None and spec.loader is not None  # a .py file always has a source loader
    module = importlib.util.module_from_spec(spec)
    # Registered so later opens (and the module's own imports of itself) find the same object.
    sys.modules[MODULE_NAME] = module
    try:
        spec.loader.exec_module(module)
    except Exception as err:
        del sys.modules[MODULE_NAME]
        raise DeviceError(f"{path}: the Walabot SDK module failed to import: {err}; reinstall the Walabot SDK package") from err
    return module


def _code(sdk: ModuleType, name: str, default: int) -> int:
    return int(getattr(sdk, name, default))


def is_unplugged(sdk: ModuleType, err: BaseException) -> bool:
    """True when a WalabotError says the instrument is absent or went away."""
    code = getattr(err, "code", None)
    gone = {
        _code(sdk, "WALABOT_INSTRUMENT_NOT_FOUND", INSTRUMENT_NOT_FOUND),
        _code(sdk, "WALABOT_DD_ERR_USB_DEVICE_WENT_DOWN", USB_DEVICE_WENT_DOWN),
    }
    return code in gone


def sdk_error_type(sdk: ModuleType) -> type[BaseException]:
    """The module's WalabotError (older wrappers may lack it: then any Exception)."""
    error_type = getattr(sdk, "WalabotError", Exception)
    return error_type if isinstance(error_type, type) and issubclass(error_type, BaseException) else Exception


def translate(sdk: ModuleType, err: BaseException, step: str) -> DeviceError:
    """Our one-line error for an SDK exception raised during `step` (e.g. "ConnectAny")."""
    if is_unplugged(sdk, err):
        return DeviceNotFoundError(f"{NOT_PLUGGED} ({step} failed)")
    code = getattr(err, "code", None)
    detail = f" (code {code})" if code is not None else ""
    return DeviceError(f"Walabot {step} failed: {err}{detail}; check the rig's [sensors.*] Walabot options and the device")
