"""saeda_model.transform and .data: window images (grid, masking, normalisation, views), the paired loader."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from model_datasets import LABELS, LIDAR, RADAR, build_dataset

from saeda_collect.dataset import open_version
from saeda_collect.errors import DatasetError
from saeda_collect.windows import WindowParams
from saeda_model.data import WindowDataset, paired_loader
from saeda_model.transform import SensorInput, ViewSpec, WindowTransform, frames_to_image, grid_indices, parse_size

pytestmark = pytest.mark.slow  # module fixtures train or start processes: not in the fast lane


def sensor(mean: float, std: float, invalid_min: int | None = None) -> SensorInput:
    return SensorInput("test", 10.0, (4, 4), "uint16", invalid_min, mean, std)


def dataset(version, sensors, split="train", view=ViewSpec(), **kw) -> WindowDataset:
    return WindowDataset(version, WindowTransform.for_version(version, sensors, view), split=split, **kw)


@pytest.fixture(scope="module")
def version(tmp_path_factory):
    return open_version(f"{build_dataset(tmp_path_factory.mktemp('data'))}@1.0.0")


def test_grid_picks_the_nearest_frame_and_fills_drops():
    seconds = np.array([0.0, 0.1, 0.2, 0.52, 0.61])  # frames near 0.3 and 0.4 dropped, jitter
    idx = grid_indices(seconds, 0.0, 10.0, 0.7)
    # grid points 0.0 .. 0.6: a drop is filled by the nearest surviving frame
    assert idx.tolist() == [0, 1, 2, 2, 3, 3, 4]


def test_meanstd_masks_invalid_pixels_normalises_and_keeps_the_valid_fraction():
    frames = np.array([[[100, 65300]], [[300, 65400]], [[200, 1000]]], dtype=np.uint16).reshape(3, 1, 2)
    frames = np.tile(frames, (1, 4, 2))  # (3, 4, 4): H, W >= 4 like real frames
    image = frames_to_image(frames, sensor(200.0, 100.0, 65300), ViewSpec("meanstd"))
    assert image.shape == (3, 4, 4) and image.dtype == np.float32
    assert image[0, 0, 0] == pytest.approx(0.0) and image[1, 0, 0] == pytest.approx(np.std([-1, 1, 0]))
    # column 1: only the valid 1000 counts -> (1000 - 200) / 100 = 8, std 0; 1 of 3 frames valid
    assert image[0, 0, 1] == pytest.approx(8.0) and image[1, 0, 1] == pytest.approx(0.0)
    assert image[2, 0, 0] == pytest.approx(1.0) and image[2, 0, 1] == pytest.approx(1 / 3)


def test_meanstd_of_a_sensor_without_invalid_codes_has_two_channels():
    frames = np.arange(3 * 4 * 4, dtype=np.uint8).reshape(3, 4, 4)
    assert frames_to_image(frames, sensor(10.0, 2.0), ViewSpec("meanstd")).shape == (2, 4, 4)


def test_stack_view_fills_masked_pixels_with_the_mean():
    frames = np.full((3, 4, 4), 65300, dtype=np.uint16)
    image = frames_to_image(frames, sensor(10.0, 2.0, 65300), ViewSpec("stack", (5, 6)))
    assert image.shape == (3, 5, 6) and np.all(image == 0.0)


def test_window_shapes_per_view_and_size(version):
    meanstd = dataset(version, ["lidar", "radar"])
    x, y = meanstd[0]
    assert x["lidar"].shape == (3, *LIDAR.shape) and x["radar"].shape == (2, *RADAR.shape)
    assert x["lidar"].dtype == torch.float32 and y in LABELS
    stack = dataset(version, ["lidar", "radar"], "test", ViewSpec("stack", (4, 6)))
    x, _ = stack[0]
    assert x["lidar"].shape == (85, 4, 6) and x["radar"].shape == (40, 4, 6)  # 5 s at 17 and 8 fps


def test_window_matches_raw_frames_normalised_with_version_stats(version):
    ds = dataset(version, ["lidar"], "val")
    row = ds.table.iloc[3]
    raw = version.window_frames(row["session_id"], int(row["window"]))["lidar"].astype(np.float64)
    stats = version.stats["lidar"]
    expected = (raw[:, 3, 5].mean() - stats.mean) / stats.std
    # the 85-point grid at 17 fps over 5 s takes each raw frame once
    assert ds[3][0]["lidar"][0, 3, 5].item() == pytest.approx(expected, rel=1e-4)
    assert ds[3][0]["lidar"][0, 0, 0].item() == 0.0  # always-invalid corner: masked


def test_paired_loader_yields_the_same_window_in_both_sensors(version):
    ds = dataset(version, ["lidar", "radar"])
    lidar_only = dataset(version, ["lidar"])
    radar_only = dataset(version, ["radar"])
    seen = 0
    for batch, labels in paired_loader(ds, batch_size=4, shuffle=True, seed=1):
        for j, y in enumerate(labels):
            i = next(i for i in range(len(ds)) if torch.equal(lidar_only[i][0]["lidar"], batch["lidar"][j]))
            assert torch.equal(radar_only[i][0]["radar"], batch["radar"][j]) and ds.labels()[i] == y
            seen += 1
    assert seen == len(ds) == 15


def test_arrays_are_numpy_stacks_and_cached(version):
    ds = dataset(version, ["radar"], "test")
    a = ds.arrays("radar")
    assert a.shape == (len(ds), 2, *RADAR.shape) and a.dtype == np.float32
    assert ds.images(0)["radar"] is ds.images(0)["radar"]  # decoded once


def test_bad_inputs_are_one_line_errors(version):
    with pytest.raises(DatasetError, match="no sensor 'sonar'"):
        dataset(version, ["sonar"])
    with pytest.raises(DatasetError, match="HxW"):
        parse_size("32by32")
    with pytest.raises(DatasetError, match="--view"):
        ViewSpec("median")
    assert parse_size("32x16") == (32, 16) and parse_size(None) is None


def test_the_transform_round_trips_and_names_both_versions_when_it_does_not_apply(version, tmp_path):
    transform = WindowTransform.for_version(version, ["lidar", "radar"], ViewSpec("meanstd", (8, 8)))
    assert WindowTransform.from_dict(transform.to_dict()) == transform
    assert transform.sensors["lidar"].invalid_min == 65300 and transform.sensors["radar"].invalid_min is None
    assert transform.input_shape("lidar") == (3, 8, 8) and transform.input_shape("radar") == (2, 8, 8)
    other = open_version(f"{build_dataset(tmp_path, seconds=12.0, window_params=WindowParams(4.0, 4.0))}@1.0.0")
    with pytest.raises(DatasetError, match=r"has windows 4 s long every 4 s, the run was trained on .* with 5 s long every 3 s"):
        transform.check_applies_to(WindowTransform.for_version(other, ["lidar", "radar"], transform.view))


def test_unlabelled_windows_are_pairs_in_the_train_split_only(tmp_path):
    v = open_version(f"{build_dataset(tmp_path, seconds=12.0, unlabelled_per_class=1)}@1.0.0")
    ds = dataset(v, ["lidar", "radar"], include_unlabelled=True)
    pairs = np.flatnonzero(~ds.labelled)
    assert len(pairs) > 0 and set(ds.table["split"]) == {"train"}
    x, y = ds[int(pairs[0])]
    assert y is None and set(x) == {"lidar", "radar"}
    with pytest.raises(DatasetError, match="unlabelled"):
        ds.labels(pairs)
    assert len(dataset(v, ["radar"])) == int(ds.labelled.sum())  # without asking, only labelled windows


def test_a_decoded_split_is_cached_under_the_versions_snapshot(version, tmp_path, monkeypatch):
    view = ViewSpec("meanstd", (8, 8))
    first = dataset(version, ["lidar", "radar"], "train", view, cache=tmp_path / "cache")
    first.decode()
    assert first.cache_folder.parent.name == version.snapshot_id and (first.cache_folder / "radar.npy").is_file()
    monkeypatch.setattr(WindowTransform, "window_image", lambda *a: pytest.fail("decoded again"))
    again = dataset(version, ["lidar", "radar"], "train", view, cache=tmp_path / "cache")
    again.decode()
    assert np.array_equal(again.arrays("radar", [2, 0]), first.arrays("radar", [2, 0]))
    assert again[1][1] == first[1][1] and torch.equal(again[1][0]["lidar"], first[1][0]["lidar"])
    other_view = dataset(version, ["radar"], "train", ViewSpec("meanstd", (6, 6)), cache=tmp_path / "cache")
    assert other_view.cache_folder != first.cache_folder  # another transform, another entry
    with pytest.raises(pytest.fail.Exception, match="decoded again"):
        other_view.decode()
