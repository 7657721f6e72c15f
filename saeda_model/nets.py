"""The paper's networks (section IV-B): conv encoder, mirrored decoder, heads.

Encoder: conv 16@2x2 -> maxpool 2 -> conv 32@3x3 -> maxpool 2 -> conv 32@3x3
-> dense to a ReLU bottleneck (100 units by default; `bottleneck_activation=
"leaky_relu"` keeps units from dying, see SAEDA). The decoder mirrors it with
2x2 upsampling; its last conv has as many filters as the input has channels and
returns logits (apply a sigmoid for the reconstruction in [0, 1]). Pooling rounds
up, so any H, W >= 4 works and the decoder crops back to the input size.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

BOTTLENECK_ACTIVATIONS = {"relu": nn.ReLU, "leaky_relu": lambda: nn.LeakyReLU(0.1)}


@dataclass(frozen=True)
class NetConfig:
    in_shape: tuple[int, int, int]  # (C, H, W) of one input image
    bottleneck: int = 100
    third_filters: int = 32  # the paper names a third conv layer but not its width
    bottleneck_activation: str = "relu"  # the paper's; "leaky_relu" (slope 0.1) cannot die

    def __post_init__(self) -> None:
        c, h, w = self.in_shape
        if c < 1 or h < 4 or w < 4:
            raise ValueError(f"input shape (C, H, W) = {self.in_shape}: need C >= 1 and H, W >= 4")
        if self.bottleneck_activation not in BOTTLENECK_ACTIVATIONS:
            raise ValueError(f"bottleneck_activation={self.bottleneck_activation!r}: use one of {', '.join(BOTTLENECK_ACTIVATIONS)}")

    @property
    def pooled_hw(self) -> tuple[int, int]:
        """Spatial size after the two ceil-mode 2x2 poolings."""
        _, h, w = self.in_shape
        return -(-h // 4), -(-w // 4)


def same_2x2(in_channels: int, out_channels: int) -> tuple[nn.Module, nn.Module]:
    """A 2x2 conv keeping H and W (Keras 'same': one extra row and column after)."""
    return nn.ZeroPad2d((0, 1, 0, 1)), nn.Conv2d(in_channels, out_channels, 2)


class Encoder(nn.Module):
    def __init__(self, cfg: NetConfig) -> None:
        super().__init__()
        c, _, _ = cfg.in_shape
        ph, pw = cfg.pooled_hw
        self.features = nn.Sequential(
            *same_2x2(c, 16),
            nn.ReLU(),
            nn.MaxPool2d(2, ceil_mode=True),
            nn.Conv2d(16, 32, 3, padding="same"),
            nn.ReLU(),
            nn.MaxPool2d(2, ceil_mode=True),
            nn.Conv2d(32, cfg.third_filters, 3, padding="same"),
            nn.ReLU(),
            nn.Flatten(),
        )
        activation = BOTTLENECK_ACTIVATIONS[cfg.bottleneck_activation]()
        self.dense = nn.Sequential(nn.Linear(cfg.third_filters * ph * pw, cfg.bottleneck), activation)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(N, C, H, W) in [0, 1] -> (N, bottleneck) features."""
        return self.dense(self.features(x))


class Decoder(nn.Module):
    def __init__(self, cfg: NetConfig) -> None:
        super().__init__()
        c, self.h, self.w = cfg.in_shape
        ph, pw = cfg.pooled_hw
        self.dense = nn.Sequential(nn.Linear(cfg.bottleneck, cfg.third_filters * ph * pw), nn.ReLU())
        self.unflatten = nn.Unflatten(1, (cfg.third_filters, ph, pw))
        self.body = nn.Sequential(
            nn.Conv2d(cfg.third_filters, 32, 3, padding="same"),
            nn.ReLU(),
            nn.Upsample(scale_factor=2),
            *same_2x2(32, 16),
            nn.ReLU(),
            nn.Upsample(scale_factor=2),
            nn.Conv2d(16, c, 3, padding="same"),
        )

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        """(N, bottleneck) -> (N, C, H, W) reconstruction logits."""
        return self.body(self.unflatten(self.dense(z)))[:, :, : self.h, : self.w]


class AutoEncoder(nn.Module):
    def __init__(self, cfg: NetConfig) -> None:
        super().__init__()
        self.encoder = Encoder(cfg)
        self.decoder = Decoder(cfg)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Returns (bottleneck features, reconstruction logits)."""
        z = self.encoder(x)
        return z, self.decoder(z)


def make_head(bottleneck: int, n_outputs: int, hidden: int = 0) -> nn.Module:
    """Classifier (logits over classes) or linear regression head on the bottleneck."""
    if hidden <= 0:
        return nn.Linear(bottleneck, n_outputs)
    return nn.Sequential(nn.Linear(bottleneck, hidden), nn.ReLU(), nn.Linear(hidden, n_outputs))
