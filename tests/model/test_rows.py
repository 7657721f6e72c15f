"""Images read a minibatch at a time: the same numbers as in memory, and bounded memory."""

import subprocess
import sys
import textwrap

import numpy as np
import pytest
import torch

import saeda_model.scaling as scaling
from saeda_model.rows import Rows, ScaledRows, take
from saeda_model.scaling import Scaler


@pytest.fixture
def images(tmp_path):
    rng = np.random.default_rng(0)
    x = rng.normal(5, 2, (50, 2, 4, 5)).astype(np.float32)
    x[3, 1, 0, 0] = np.nan
    path = tmp_path / "x.npy"
    np.save(path, x)
    return x, np.load(path, mmap_mode="r")


def test_rows_of_a_memory_map_read_what_is_asked_for(images):
    x, mapped = images
    rows = Rows(mapped, np.array([7, 2, 40, 11]))
    assert rows.shape == (4, 2, 4, 5) and len(rows) == 4
    assert np.array_equal(rows[np.array([2, 0])], x[[40, 7]], equal_nan=True)
    assert np.array_equal(rows[1:3], x[[2, 40]], equal_nan=True)
    assert np.array_equal(rows.take(np.array([3, 0]))[:], x[[11, 7]], equal_nan=True)
    assert np.array_equal(np.asarray(rows), x[[7, 2, 40, 11]], equal_nan=True)
    with pytest.raises(ValueError, match="expected \\(N, C, H, W\\)"):
        Rows(x[0])


@pytest.mark.parametrize("method", ["minmax", "quantile"])
def test_a_scaler_fitted_block_by_block_equals_one_fitted_on_the_concatenation(images, method):
    x, mapped = images
    whole = Scaler.fit(np.concatenate([x, x[:9] * 3]), method)
    assert Scaler.fit([Rows(mapped), x[:9] * 3], method) == whole


def test_quantiles_of_more_values_than_the_cap_come_from_evenly_spaced_rows(images, monkeypatch):
    x, mapped = images
    monkeypatch.setattr(scaling, "QUANTILE_VALUES", 200)  # 50 rows of 20 values: every 5th row
    assert Scaler.fit(Rows(mapped), "quantile") == Scaler.fit(x[::5], "quantile")


def test_scaled_rows_give_the_eagerly_scaled_images_bit_for_bit(images):
    x, mapped = images
    scaler = Scaler.fit(x, "quantile")
    eager = torch.from_numpy(scaler.transform(x))
    lazy = ScaledRows(Rows(mapped), scaler)
    idx = torch.tensor([4, 3, 49])
    assert torch.equal(lazy[idx], eager[idx])
    held_out = take(lazy, np.array([10, 3]))
    assert isinstance(held_out, ScaledRows) and torch.equal(held_out[0:2], eager[[10, 3]])
    assert torch.equal(take(eager, np.array([10, 3])), eager[[10, 3]])


OUT_OF_CORE = """
import sys, threading, time
import numpy as np, torch
import saeda_model.scaling
from saeda_model import Distill

# The quantiles' sample is a fixed cost (its own test above); what must not grow with n is the rest.
saeda_model.scaling.QUANTILE_VALUES = 1 << 16

def anon_kb():
    for line in open("/proc/self/status"):
        if line.startswith("RssAnon:"):
            return int(line.split()[1])

folder, n = sys.argv[1], int(sys.argv[2])
rng = np.random.default_rng(0)
for name, c in (("source", 16), ("target", 8)):  # many channels: many bytes for little compute
    out = np.lib.format.open_memmap(f"{folder}/{name}.npy", mode="w+", dtype=np.float32, shape=(n, c, 16, 16))
    for start in range(0, n, 1000):
        out[start : start + 1000] = rng.random((min(1000, n - start), c, 16, 16), dtype=np.float32)
    out.flush()
    del out
xs, xt = (np.load(f"{folder}/{name}.npy", mmap_mode="r") for name in ("source", "target"))
y = np.arange(n) % 4
model = Distill(seed=0, max_epochs=1, patience=1, bottleneck=8)
model.fit(xs[:8], y[:8], xt[:8], y[:8], xt, X_source_paired=xs)  # warm up torch's allocator
before, peak, done = anon_kb(), [0], threading.Event()

def watch():
    while not done.is_set():
        peak[0] = max(peak[0], anon_kb())
        time.sleep(0.005)

watcher = threading.Thread(target=watch)
watcher.start()
model.fit(xs, y, xt[:40], y[:40], xt, X_source_paired=xs)
predicted = model.predict(xt)
done.set()
watcher.join()
print((peak[0] - before) * 1024, xs.nbytes + xt.nbytes, len(predicted))
"""


@pytest.mark.slow
def test_a_fit_on_memory_mapped_windows_never_holds_them(tmp_path):
    """Distill over memory-mapped source windows and pairs (147 MB of images): the
    process's anonymous memory grows by far less than the images (scaling them all at
    once held a float32 copy of each domain's images and float64 temporaries: over 2x;
    measured here 12-31 MB, most of it the allocator's, not growing with n)."""
    n = 6_000
    run = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(OUT_OF_CORE), str(tmp_path), str(n)], capture_output=True, text=True, timeout=300
    )
    assert run.returncode == 0, run.stderr[-2000:]
    grown, image_bytes, predicted = map(int, run.stdout.split())
    assert predicted == n
    assert grown < 0.3 * image_bytes, f"anonymous memory grew {grown / 1e6:.0f} MB for {image_bytes / 1e6:.0f} MB of images"
