"""A pack is plain Zarr v3 read without saeda; an HDF5 export imports back to the same dataset."""

import hashlib
import json

import numpy as np
import pytest
from dataset_helpers import build_dataset
from stock_zarr import run_without_saeda
from typer.testing import CliRunner

from saeda_collect.cli.main import app
from saeda_collect.dataset import open_version

runner = CliRunner()

PLAIN_READER = """
import json
import zarr
root = zarr.open_group(zarr.storage.ZipStore(sys.argv[1], mode="r"), mode="r")
sid = sys.argv[2]
frames = root[f"sessions/{sid}/lidar/frames"]
windows = root[f"sessions/{sid}"].attrs["windows"]
span = windows[1]["spans"]["lidar"]
print(json.dumps({"version": root.attrs["release"]["version"], "sum": int(frames[span["start"]:span["stop"]].sum()),
                  "shape": list(frames.shape)}))
"""


@pytest.mark.slow
def test_pack_reads_with_plain_zarr(tmp_path, dataset_at):
    path, _ = build_dataset(tmp_path, ["tiles"], seconds=12, at=dataset_at("ds"))
    out = tmp_path / "floor-1.0.0.zarr.zip"
    result = runner.invoke(app, ["dataset", "pack", f"{path}@1.0.0", "-o", str(out)])
    assert result.exit_code == 0, result.output
    sha = (tmp_path / "floor-1.0.0.zarr.zip.sha256").read_text().split()
    assert sha == [hashlib.sha256(out.read_bytes()).hexdigest(), out.name]
    v = open_version(f"{path}@1.0.0")
    sid = v.sessions()[0]
    proc = run_without_saeda(PLAIN_READER, str(out), sid, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    seen = json.loads(proc.stdout)
    assert seen["version"] == "1.0.0"
    assert seen["sum"] == int(v.window_frames(sid, 1)["lidar"].sum())
    assert seen["shape"] == [v.session(sid).n_frames("lidar"), 6, 16]
    assert runner.invoke(app, ["dataset", "verify", str(out)]).exit_code == 0
    data = bytearray(out.read_bytes())
    data[-1] ^= 0xFF
    out.write_bytes(bytes(data))
    assert runner.invoke(app, ["dataset", "verify", str(out)]).exit_code == 2


@pytest.mark.slow
def test_hdf5_round_trip(tmp_path, dataset_at):
    path, _ = build_dataset(tmp_path, ["tiles", "wet_tiles"], seconds=20, at=dataset_at("ds"))
    h5 = tmp_path / "floor.h5"
    assert runner.invoke(app, ["dataset", "export", f"{path}@1.0.0", "--format", "hdf5", "-o", str(h5)]).exit_code == 0
    copy = dataset_at("copy")
    result = runner.invoke(app, ["dataset", "import", str(h5), copy])
    assert result.exit_code == 0, result.output
    a, b = open_version(f"{path}@1.0.0"), open_version(f"{copy}@1.0.0")
    assert a.sessions() == b.sessions()
    assert a.window_table().equals(b.window_table())  # windows, labels, splits
    assert a.stats == b.stats
    for sid in a.sessions():
        assert a.labels(sid) == b.labels(sid)
        for sensor in ("lidar", "radar"):
            np.testing.assert_array_equal(a.session(sid).frames(sensor)[:], b.session(sid).frames(sensor)[:])
            np.testing.assert_array_equal(a.session(sid).stamps_ns(sensor), b.session(sid).stamps_ns(sensor))
    assert runner.invoke(app, ["dataset", "verify", f"{copy}@1.0.0"]).exit_code == 0
