"""Simulated rig: seeded surface models rendered as lidar depth and radar power frames."""

from saeda_collect.simulation.render import LidarRenderer, RadarRenderer, make_renderer, render_frames
from saeda_collect.simulation.scene import Scene, default_scene_seed
from saeda_collect.simulation.surfaces import Surface, get_surface

__all__ = [
    "LidarRenderer",
    "RadarRenderer",
    "Scene",
    "Surface",
    "default_scene_seed",
    "get_surface",
    "make_renderer",
    "render_frames",
]
