"""The mean/std view of a window of frames: per pixel, over time, the mean and spread of its
valid samples and the fraction of them that is valid.

One function for both sides that summarise windows this way: the trainer's input images
(saeda_model.transform, on normalised samples) and the simulator's calibration features
(simulation.features, in the sensor's units).
"""

from __future__ import annotations

import numpy as np


def meanstd(samples: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mean, std, valid fraction), each (H, W) float64, of `samples` (T, H, W) float32 over
    time, counting only the samples where `valid` (T, H, W) bool is set; mean and std are
    0 where a pixel has no valid sample. The std is the population one, from the mean
    (two passes: float32 samples keep their precision)."""
    count = valid.sum(axis=0)
    per_pixel = np.maximum(count, 1)
    mean = np.where(valid, samples, 0).sum(axis=0) / per_pixel
    var = np.where(valid, (samples - mean) ** 2, 0).sum(axis=0) / per_pixel
    return mean, np.sqrt(var), count / len(samples)
