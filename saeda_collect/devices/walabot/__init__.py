"""Vayyar Walabot radar driver (vendor WalabotAPI imported lazily on open).

`facts` holds its defaults (arena, rate); `driver.WalabotSensor` is the `Sensor`,
imported through the device registry (or by name), so that the rig config can read
`facts` without importing the driver, which imports the config.
"""
