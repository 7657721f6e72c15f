"""SourceOnly: the no-adaptation reference (paper's "source -> target" without DA).

One encoder + head trained with the source labels only. At prediction, target
windows are mapped onto the source's input shape (`scaling.match_shape`: bilinear
resize of H, W; channels averaged then repeated) after scaling with the target's
own training statistics, and fed to the source model. This is the honest "no
adaptation" floor: nothing about the target is learned except its value range.
"""

from __future__ import annotations

import numpy as np
import torch

from saeda_model.methods.base import FitData, Method
from saeda_model.rows import ScaledRows
from saeda_model.scaling import match_shape


class OneDomainMethod(Method):
    """An encoder + head trained with the labels of one domain (`trained_on`: the target
    where the class `trains_on_target_only`, else the source)."""

    @property
    def trained_on(self) -> str:
        return "target" if self.trains_on_target_only else "source"

    def _build(self) -> None:
        self.nets["encoder"] = self.new_encoder(self.trained_on)
        self.nets["head"] = self.new_head()

    def _fit(self, data: FitData, rng: np.random.Generator) -> None:
        x, y = (data.xs, data.ys) if self.trained_on == "source" else (data.xt, data.yt)
        enc, head = self.nets["encoder"], self.nets["head"]
        # Held-out sessions of the trained domain decide when to stop, where given.
        val: list[torch.Tensor | ScaledRows] | None = None
        if self.trained_on == "target" and data.xv is not None and data.yv is not None:
            val = [data.xv, data.yv]
        hist = self.fit_supervised([enc, head], lambda b: head(enc(b)), x, y, rng, stage="supervised", val_tensors=val)
        hist["held_out"] = "validation windows" if val else "a share of the training rows"

    def _to_model_input(self, x: torch.Tensor) -> torch.Tensor:
        return x

    def _target_outputs(self, x: torch.Tensor) -> torch.Tensor:
        outputs: torch.Tensor = self.nets["head"](self._embed_target(x))
        return outputs

    def _embed_target(self, x: torch.Tensor) -> torch.Tensor:
        features: torch.Tensor = self.nets["encoder"](self._to_model_input(x))
        return features


class SourceOnly(OneDomainMethod):
    """Trained on source labels only; target windows are resized into the source model."""

    trains_on_source_only = True

    def _to_model_input(self, x: torch.Tensor) -> torch.Tensor:
        return match_shape(x, self.fitted.shapes["source"])
