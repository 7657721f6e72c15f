"""What the rig's Walabot delivers unless its rig file says otherwise: pure constants, read
by the rig config and the simulator without importing the driver."""

from __future__ import annotations

# The arena of design.md's example rig: R 10-200 cm, theta +-15 deg, phi +-45 deg. Its
# slice image (the sensor profile's default) is (phi, r) bins: (61, 96).
DEFAULT_ARENA = {"r": [10.0, 200.0, 2.0], "theta": [-15.0, 15.0, 5.0], "phi": [-45.0, 45.0, 1.5]}
NOMINAL_FPS = 8.0  # frames a second the rig triggers it at (design.md)
