"""Driver name -> class, imported only when that driver is used.

Keeps vendor SDKs and pyserial out of processes that never touch them.
"""

from __future__ import annotations

from importlib import import_module

from saeda_collect.config import SensorConfig
from saeda_collect.devices.base import Sensor
from saeda_collect.errors import ConfigError

DRIVERS: dict[str, str] = {
    "hps3d": "saeda_collect.devices.hps3d.driver:HPS3DSensor",
    "walabot": "saeda_collect.devices.walabot.driver:WalabotSensor",
    "simulated": "saeda_collect.simulation.sensor:SimulatedSensor",
}


def make_sensor(config: SensorConfig) -> Sensor:
    """Build (without opening) the driver the rig names for this sensor."""
    try:
        target = DRIVERS[config.driver]
    except KeyError as err:
        raise ConfigError(f"sensors.{config.name}.driver: unknown driver {config.driver!r}; expected one of {sorted(DRIVERS)}") from err
    module_name, class_name = target.split(":")
    return getattr(import_module(module_name), class_name)(config)
