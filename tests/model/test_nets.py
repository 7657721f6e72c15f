"""saeda_model.nets shapes for any H, W >= 4, and saeda_model.scaling."""

import numpy as np
import pytest
import torch

from saeda_model.nets import AutoEncoder, Decoder, Encoder, NetConfig, make_head
from saeda_model.scaling import Scaler, match_shape


@pytest.mark.parametrize("shape", [(1, 4, 4), (1, 8, 8), (2, 6, 10), (3, 5, 7), (1, 29, 59)])
@pytest.mark.slow
def test_autoencoder_keeps_any_input_shape(shape) -> None:
    cfg = NetConfig(in_shape=shape, bottleneck=12)
    z, logits = AutoEncoder(cfg)(torch.rand(3, *shape))
    assert z.shape == (3, 12) and (z >= 0).all()  # ReLU bottleneck
    assert logits.shape == (3, *shape)
    assert Encoder(cfg)(torch.rand(2, *shape)).shape == (2, 12)
    assert Decoder(cfg)(torch.rand(2, 12)).shape == (2, *shape)


def test_too_small_images_are_refused_with_the_shape() -> None:
    with pytest.raises(ValueError, match=r"\(1, 3, 8\)"):
        NetConfig(in_shape=(1, 3, 8))


def test_leaky_bottleneck_passes_negative_features_and_unknown_activations_are_refused() -> None:
    cfg = NetConfig(in_shape=(1, 8, 8), bottleneck=64, bottleneck_activation="leaky_relu")
    z = Encoder(cfg)(torch.rand(16, 1, 8, 8))
    assert (z < 0).any() and (z > 0).any()  # a ReLU would have zeroed every negative unit
    with pytest.raises(ValueError, match="bottleneck_activation='tanh'"):
        NetConfig(in_shape=(1, 8, 8), bottleneck_activation="tanh")


def test_heads() -> None:
    assert make_head(10, 4)(torch.rand(5, 10)).shape == (5, 4)
    assert make_head(10, 1, hidden=8)(torch.rand(5, 10)).shape == (5, 1)


def test_scaler_maps_training_range_to_unit_interval_per_channel() -> None:
    rng = np.random.default_rng(0)
    X = np.stack([rng.normal(100, 10, (20, 6, 6)), rng.normal(-3, 0.1, (20, 6, 6))], axis=1)
    s = Scaler.fit(X)
    out = s.transform(X)
    assert out.dtype == np.float32 and out.min() == 0.0 and out.max() == pytest.approx(1.0)
    for c in range(2):
        assert out[:, c].min() == 0.0 and out[:, c].max() == pytest.approx(1.0)
    assert s.transform(X * 10)[:, 0].max() == 1.0  # clipped outside the training range
    assert Scaler.from_dict(s.to_dict()) == s


def test_quantile_scaler_ignores_outliers_and_constant_channels_map_to_zero() -> None:
    X = np.zeros((10, 2, 4, 4))
    X[:, 0] = np.linspace(0, 1, 160).reshape(10, 4, 4)
    X[0, 0, 0, 0] = 1e6  # one saturated bin
    s = Scaler.fit(X, "quantile", (0.0, 0.99))
    assert s.high[0] < 2.0
    out = s.transform(X)
    assert np.all(out[:, 1] == 0.0) and np.isfinite(out).all()
    with pytest.raises(ValueError, match="scaling 'zscore'"):
        Scaler.fit(X, "zscore")
    with pytest.raises(ValueError, match=r"expected \(N, 2, H, W\)"):
        s.transform(np.zeros((3, 1, 4, 4)))


def test_match_shape_resizes_and_matches_channels() -> None:
    x = torch.rand(3, 2, 6, 10)
    y = match_shape(x, (1, 8, 8))
    assert y.shape == (3, 1, 8, 8)
    three = match_shape(torch.rand(2, 1, 5, 5), (3, 5, 5))
    assert three.shape == (2, 3, 5, 5) and torch.equal(three[:, 0], three[:, 2])
    assert torch.equal(match_shape(x, (2, 6, 10)), x)
