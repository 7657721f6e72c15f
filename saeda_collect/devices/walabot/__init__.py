"""Vayyar Walabot radar driver (vendor WalabotAPI imported lazily on open)."""

from saeda_collect.devices.walabot.driver import WalabotOptions, WalabotSensor

__all__ = ["WalabotOptions", "WalabotSensor"]
