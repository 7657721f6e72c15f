"""Hypersen HPS-3D160 solid-state ToF lidar over USB CDC-ACM serial.

`protocol` is pure (constants, encoders, decoders, framers); `driver.HPS3DSensor`
is the `Sensor`; `emulator.HPS3DEmulator` is a pty test/dev double (the driver
never imports it). The driver is imported lazily through the device registry.
"""

from saeda_collect.devices.hps3d.protocol import DepthFrame, PacketFramer, decode_depth_frame, encode_command

__all__ = ["DepthFrame", "PacketFramer", "decode_depth_frame", "encode_command"]
