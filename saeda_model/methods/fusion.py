"""Fusion: both sensors at inference, the paper's "radar + lidar" column (upper bound).

Two encoders (one per sensor, each the paper's encoder for its own image shape),
their bottlenecks concatenated, one head; trained end to end on PAIRED labelled
windows (row i of X_a and row i of X_b are the same window). It answers "how good
would the robot be if it kept both sensors", the figure transfer tries to approach.

    m = Fusion(task="classification", seed=0).fit(X_radar, y, X_lidar)
    y_hat = m.predict(X_radar_new, X_lidar_new)
    z = m.embed(X_radar_new, X_lidar_new)        # (N, 2 * bottleneck)

Its fit takes one labelled paired set instead of the source/target signature, since
no domain is unlabelled here.
"""

from __future__ import annotations

from typing import Self

import numpy as np
import torch

from saeda_model.methods.checks import Images, ModelError, check_images, check_pair, chw
from saeda_model.methods.label_encoding import LabelEncoding
from saeda_model.methods.model import Fitted, Model


class Fusion(Model):
    """Encoder per sensor, concatenated bottlenecks, one head; needs both at inference.

    A sibling of `Method`, not one: no domain is adapted to another, so it has its own
    fit / predict / embed on paired windows of both sensors."""

    domains = ("a", "b")
    fuses_sensors = True

    def fit(self, X_a: Images, y: np.ndarray, X_b: Images) -> Self:
        """Train on paired windows: X_a (N, Ca, Ha, Wa), X_b (N, Cb, Hb, Wb), labels y (N,)."""
        X_a, y = check_pair(X_a, y, "a")
        X_b = check_images(X_b, "X_b")
        _check_same_windows(X_a, X_b)  # before any state changes
        encoding = LabelEncoding.fit(self.problem, y)
        scalers = self._fit_scalers({"a": [X_a], "b": [X_b]})
        self.fitted_ = Fitted({"a": chw(X_a), "b": chw(X_b)}, scalers, encoding)
        x, y_encoded = self._flat(X_a, X_b), encoding.encode(y).to(self.device)
        self._train_new_nets(lambda rng: self.fit_supervised([self.nets], self._forward_flat, x, y_encoded, rng, stage="supervised"))
        return self

    def predict(self, X_a: Images, X_b: Images) -> np.ndarray:
        """Labels (or floats) for paired windows of both sensors."""
        return self.fitted.encoding.decode(self._infer(self._forward_flat, self._flat(X_a, X_b)))

    def embed(self, X_a: Images, X_b: Images) -> np.ndarray:
        """Concatenated bottleneck features (N, 2 * bottleneck)."""
        return self._infer(self._features_flat, self._flat(X_a, X_b)).cpu().numpy()

    def _build(self) -> None:
        self.nets["encoder_a"] = self.new_encoder("a")
        self.nets["encoder_b"] = self.new_encoder("b")
        self.nets["head"] = self.new_head(2 * self.settings.bottleneck)

    def _flat(self, X_a: Images, X_b: Images) -> torch.Tensor:
        """Both sensors' scaled windows side by side in one (N, D_a + D_b) tensor, so
        the shared loops (which take row-aligned tensors) can batch them together.
        Fusion (the both-sensors reference) holds its images in memory."""
        _check_same_windows(X_a, X_b)
        return torch.cat([self.scale("a", X_a)[:].flatten(1), self.scale("b", X_b)[:].flatten(1)], dim=1)

    def _features_flat(self, x: torch.Tensor) -> torch.Tensor:
        sa, sb = self.fitted.shapes["a"], self.fitted.shapes["b"]
        na = int(np.prod(sa))
        xa, xb = x[:, :na].reshape(-1, *sa), x[:, na:].reshape(-1, *sb)
        return torch.cat([self.nets["encoder_a"](xa), self.nets["encoder_b"](xb)], dim=1)

    def _forward_flat(self, x: torch.Tensor) -> torch.Tensor:
        outputs: torch.Tensor = self.nets["head"](self._features_flat(x))
        return outputs


def _check_same_windows(X_a: Images, X_b: Images) -> None:
    if len(X_b) != len(X_a):
        raise ModelError(f"X_b has {len(X_b)} windows, X_a {len(X_a)}: fusion needs the same windows from both sensors")
