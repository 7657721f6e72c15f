"""Crafted and broken run folders: `evaluate` and `predict` refuse each with one line
naming the file and the field (no traceback), and a crafted size is refused before
anything of that size is built; `train --out` is checked before training and a run
folder appears under its final name only when complete."""

from __future__ import annotations

import json
import pickle
import shutil
import subprocess
import sys
import time
import zipfile
from collections.abc import Callable
from fractions import Fraction
from pathlib import Path
from typing import Any

import pytest
import torch
from bombs import saeda_peak_rss, traced_peak
from fault_fixtures import readonly  # noqa: F401 - a fixture
from model_datasets import build_dataset
from typer.testing import CliRunner

from saeda_collect.cli.main import app
from saeda_model.live import GRACE_S
from saeda_model.methods.checkpoint import MAX_PICKLE_BYTES
from saeda_model.methods.settings import MAX_BOTTLENECK, MAX_THREADS
from saeda_model.transform import MAX_IMAGE_SIDE, MAX_IMAGE_VALUES, MAX_WINDOW_FRAMES

pytestmark = pytest.mark.slow  # module fixtures train or start processes: not in the fast lane

runner = CliRunner()
SAEDA = str(Path(sys.executable).with_name("saeda"))
TRAIN = ["--method", "saeda", "--labelled-per-class", "2", "--epochs", "2", "--size", "8x8"]


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> tuple[Path, Path, Path]:
    """(dataset, run folder, a session folder) of one small real SAEDA run."""
    root = tmp_path_factory.mktemp("hostile")
    ds = build_dataset(root, seconds=12.0)
    run = root / "runs" / "saeda"
    result = runner.invoke(app, ["train", f"{ds}@1.0.0", *TRAIN, "--out", str(run)])
    assert result.exit_code == 0, result.output
    return ds, run, sorted((root / "sessions").iterdir())[0]


def write_config(text: str | bytes) -> Callable[[Path], None]:
    def edit(run: Path) -> None:
        path = run / "config.json"
        path.write_bytes(text if isinstance(text, bytes) else text.encode())

    return edit


def edit_config(change: Callable[[dict[str, Any]], None]) -> Callable[[Path], None]:
    def edit(run: Path) -> None:
        doc = json.loads((run / "config.json").read_text())
        change(doc)
        (run / "config.json").write_text(json.dumps(doc))

    return edit


def edit_checkpoint(change: Callable[[dict[str, Any]], Any]) -> Callable[[Path], None]:
    """Rewrite model.pt with `change(doc)` applied (or saved in its place, if it returns one)."""

    def edit(run: Path) -> None:
        doc = torch.load(run / "model.pt", weights_only=True)
        replaced = change(doc)
        torch.save(doc if replaced is None else replaced, run / "model.pt")

    return edit


def write_checkpoint(data: bytes) -> Callable[[Path], None]:
    return lambda run: (run / "model.pt").write_bytes(data)


DELETE = object()


def setitem(path: str | tuple[str, ...], value: Any) -> Callable[[dict[str, Any]], None]:
    """doc[a][b]... = value for path 'a.b...' or (a, b, ...) (weight names hold dots); DELETE removes the key."""

    def change(doc: dict[str, Any]) -> None:
        *parents, key = path.split(".") if isinstance(path, str) else path
        for p in parents:
            doc = doc[p]
        if value is DELETE:
            del doc[key]
        else:
            doc[key] = value

    return change


class Evil:
    """Any class: its pickle names a global, which a weights-only load must refuse."""


# (id, edit of a good run folder, what the one-line error must name)
VARIANTS = [
    ("config-bad-json", write_config('{"format": "saeda-run/1",'), ["config.json", "JSON"]),
    ("config-empty", write_config(""), ["config.json", "JSON"]),
    ("config-not-utf8", write_config(b'{"format": "saeda-run/1", "x": "\xff\xfe"}'), ["config.json", "UTF-8"]),
    ("config-not-an-object", write_config("[1, 2, 3]"), ["config.json", "object"]),
    ("config-no-spec", edit_config(setitem("spec", DELETE)), ["config.json", "spec"]),
    ("config-spec-not-a-dict", edit_config(setitem("spec", "saeda")), ["config.json", "spec"]),
    ("config-method-type", edit_config(setitem("spec.method", 5)), ["config.json", "spec.method"]),
    ("config-method-unknown", edit_config(setitem("spec.method", "magic")), ["config.json", "spec.method", "magic"]),
    ("config-target-type", edit_config(setitem("spec.target", ["radar"])), ["config.json", "spec.target"]),
    ("config-target-unknown", edit_config(setitem("spec.target", "sonar")), ["config.json", "spec.target", "sonar"]),
    ("config-seed-type", edit_config(setitem("spec.seed", "zero")), ["config.json", "spec.seed"]),
    ("config-view-type", edit_config(setitem("spec.view", [1])), ["config.json", "spec.view"]),
    ("config-spec-unknown-field", edit_config(setitem("spec.colour", "red")), ["config.json", "spec.colour"]),
    ("config-task-type", edit_config(setitem("dataset.task", 7)), ["config.json", "dataset.task"]),
    ("config-no-dataset", edit_config(setitem("dataset", DELETE)), ["config.json", "dataset"]),
    (
        "config-window-params",
        edit_config(setitem("dataset.window_params.length_s", -5)),
        ["config.json", "dataset.window_params", "length_s"],
    ),
    ("config-window-params-type", edit_config(setitem("dataset.window_params", [4.0])), ["config.json", "dataset.window_params", "dict"]),
    ("config-world-size-type", edit_config(setitem("world_size", "two")), ["config.json", "world_size"]),
    ("config-counts-type", edit_config(setitem("counts.test", 1.5)), ["config.json", "counts.test"]),
    ("config-labelled-windows-type", edit_config(setitem("labelled_windows", "all")), ["config.json", "labelled_windows"]),
    ("config-transform-format", edit_config(setitem("transform.format", "other/9")), ["config.json", "transform.format"]),
    (
        "config-budget-type",
        edit_config(setitem("labelled_per_class_drawn.tiles", "two")),
        ["config.json", "labelled_per_class_drawn.tiles"],
    ),
    ("checkpoint-garbage", write_checkpoint(b"not a checkpoint at all"), ["model.pt", "not a saeda checkpoint"]),
    ("checkpoint-empty", write_checkpoint(b""), ["model.pt", "not a saeda checkpoint"]),
    (
        "checkpoint-pickle",
        write_checkpoint(pickle.dumps({"format": "saeda-model-checkpoint/1", "x": Evil()})),
        ["model.pt", "not a saeda checkpoint"],
    ),
    ("checkpoint-pickle-torch", edit_checkpoint(lambda doc: doc | {"history": Fraction(1, 3)}), ["model.pt", "not a saeda checkpoint"]),
    ("checkpoint-not-a-dict", edit_checkpoint(lambda doc: [doc["format"], doc["config"]]), ["model.pt", "dict"]),
    ("checkpoint-method-type", edit_checkpoint(setitem("method", 3)), ["model.pt", "method"]),
    ("checkpoint-config-type", edit_checkpoint(setitem("config", "big")), ["model.pt", "config"]),
    ("checkpoint-bottleneck-type", edit_checkpoint(setitem("config.bottleneck", "100")), ["model.pt", "config.bottleneck"]),
    ("checkpoint-lr-type", edit_checkpoint(setitem("config.lr", [0.1])), ["model.pt", "config.lr"]),
    ("checkpoint-unknown-setting", edit_checkpoint(setitem("config.colour", "red")), ["model.pt", "config.colour"]),
    ("checkpoint-device", edit_checkpoint(setitem("config.device", "toaster")), ["model.pt", "config.device"]),
    ("checkpoint-device-meta", edit_checkpoint(setitem("config.device", "meta")), ["model.pt", "config.device"]),
    ("checkpoint-threads", edit_checkpoint(setitem("config.n_threads", 10**6)), ["model.pt", "config.n_threads", str(MAX_THREADS)]),
    (
        "checkpoint-bottleneck-huge",
        edit_checkpoint(setitem("config.bottleneck", 200_000_000)),
        ["model.pt", "config.bottleneck", str(MAX_BOTTLENECK)],
    ),
    ("checkpoint-no-fitted", edit_checkpoint(setitem("fitted", DELETE)), ["model.pt", "fitted"]),
    ("checkpoint-shape-type", edit_checkpoint(setitem("fitted.shapes.target", "2x8x8")), ["model.pt", "fitted.shapes.target"]),
    ("checkpoint-shape-domain", edit_checkpoint(setitem("fitted.shapes.source", DELETE)), ["model.pt", "fitted.shapes", "source"]),
    ("checkpoint-no-scaler", edit_checkpoint(setitem("fitted.scalers.target", DELETE)), ["model.pt", "fitted.scalers", "target"]),
    ("checkpoint-scaler-low", edit_checkpoint(setitem("fitted.scalers.target.low", DELETE)), ["model.pt", "fitted.scalers.target.low"]),
    (
        "checkpoint-scaler-channels",
        edit_checkpoint(setitem("fitted.scalers.target.high", [1.0])),
        ["model.pt", "fitted.scalers.target.high"],
    ),
    (
        "checkpoint-scaler-nan",
        edit_checkpoint(setitem("fitted.scalers.target.high", [float("nan"), 1.0])),
        ["model.pt", "fitted.scalers.target.high"],
    ),
    ("checkpoint-levels-type", edit_checkpoint(setitem("fitted.targets.levels", "tiles")), ["model.pt", "fitted.targets.levels"]),
    ("checkpoint-task", edit_checkpoint(setitem("fitted.targets.task", "ranking")), ["model.pt", "fitted.targets.task"]),
    ("checkpoint-std-zero", edit_checkpoint(setitem("fitted.targets.std", 0.0)), ["model.pt", "fitted.targets.std"]),
    ("checkpoint-weights-type", edit_checkpoint(setitem("weights", [1, 2])), ["model.pt", "weights"]),
    (
        "checkpoint-weight-not-a-tensor",
        edit_checkpoint(setitem(("weights", "head.1.bias"), [0.0, 0.0, 0.0])),
        ["model.pt", "weights", "head.1.bias"],
    ),
    (
        "checkpoint-weight-dtype",
        edit_checkpoint(setitem(("weights", "head.1.bias"), torch.zeros(3, dtype=torch.int64))),
        ["model.pt", "weights", "head.1.bias", "int64"],
    ),
    (
        "checkpoint-weight-meta",
        edit_checkpoint(setitem(("weights", "head.1.bias"), torch.empty(3, device="meta"))),
        ["model.pt", "weights", "head.1.bias", "dense"],
    ),
    (
        "checkpoint-weight-shape",
        edit_checkpoint(setitem(("weights", "head.1.weight"), torch.zeros(3, 50))),
        ["model.pt", "weights", "head.1.weight"],
    ),
    ("checkpoint-weight-missing", edit_checkpoint(setitem(("weights", "head.1.bias"), DELETE)), ["model.pt", "weights", "head.1.bias"]),
    (
        "checkpoint-weight-unknown",
        edit_checkpoint(setitem(("weights", "extra.weight"), torch.zeros(2))),
        ["model.pt", "weights", "extra.weight"],
    ),
    ("checkpoint-no-inputs", edit_checkpoint(setitem("inputs", None)), ["model.pt", "window transform"]),
    ("checkpoint-inputs-type", edit_checkpoint(setitem("inputs", "meanstd")), ["model.pt", "inputs"]),
    ("checkpoint-window-huge", edit_checkpoint(setitem("inputs.window.length_s", 1e9)), ["model.pt", "inputs.window", "length_s"]),
    # within the window parameters' range, but 51,000 lidar frames a window
    (
        "checkpoint-window-frames",
        edit_checkpoint(setitem("inputs.window.length_s", 3000.0)),
        ["model.pt", "inputs.window.length_s", str(MAX_WINDOW_FRAMES)],
    ),
    ("checkpoint-window-type", edit_checkpoint(setitem("inputs.window.length_s", "5")), ["model.pt", "inputs.window", "length_s"]),
    ("checkpoint-window-missing", edit_checkpoint(setitem("inputs.window", {})), ["model.pt", "inputs.window", "length_s"]),
    ("checkpoint-stride-tiny", edit_checkpoint(setitem("inputs.window.stride_s", 1e-9)), ["model.pt", "inputs.window", "stride_s"]),
    (
        "checkpoint-image-values",
        edit_checkpoint(setitem("inputs.view", {"view": "stack", "size": [1024, 1024]})),
        ["model.pt", "inputs", str(MAX_IMAGE_VALUES)],
    ),
    (
        "checkpoint-view-size-huge",
        edit_checkpoint(setitem("inputs.view.size", [100_000, 100_000])),
        ["model.pt", "inputs.view.size", str(MAX_IMAGE_SIDE)],
    ),
    (
        "checkpoint-inputs-other-size",
        edit_checkpoint(setitem("inputs.view.size", [12, 12])),
        ["model.pt", "fitted.shapes.target", "(2, 12, 12)"],
    ),
    ("checkpoint-view-unknown", edit_checkpoint(setitem("inputs.view.view", "xray")), ["model.pt", "inputs.view.view"]),
    ("checkpoint-fps-nan", edit_checkpoint(setitem("inputs.sensors.radar.fps", float("nan"))), ["model.pt", "inputs.sensors.radar.fps"]),
    ("checkpoint-norm-missing", edit_checkpoint(setitem("inputs.sensors.radar.std", DELETE)), ["model.pt", "inputs.sensors.radar.std"]),
    (
        "checkpoint-frame-shape",
        edit_checkpoint(setitem("inputs.sensors.radar.frame_shape", [6])),
        ["model.pt", "inputs.sensors.radar.frame_shape"],
    ),
    ("checkpoint-no-target-sensor", edit_checkpoint(setitem("inputs.sensors.radar", DELETE)), ["model.pt", "inputs.sensors", "radar"]),
]


@pytest.fixture
def crafted(trained, tmp_path) -> Path:
    """A copy of the good run folder, to craft."""
    _, run, _ = trained
    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    return copy


def refused(args: list[str], names: list[str], *, after_progress: bool = False) -> str:
    """The one-line error of a refused command (after its progress bars, if it trained)."""
    result = runner.invoke(app, args)
    out = result.output
    assert isinstance(result.exception, SystemExit) and result.exit_code == 2, f"crashed or passed ({result.exception!r}):\n{out}"
    assert "Traceback" not in out and (after_progress or out.strip().count("\n") == 0), out
    line = out.strip().splitlines()[-1]
    assert line.startswith("error: "), out
    for name in names:
        assert name in line, f"{name!r} not in {line!r}"
    return line


VARIANTS_BY_ID = {v[0]: v[1] for v in VARIANTS}


@pytest.mark.parametrize(("edit", "names"), [v[1:] for v in VARIANTS], ids=[v[0] for v in VARIANTS])
def test_evaluate_and_predict_refuse_a_crafted_run_in_one_line(trained, crafted, edit, names):
    _, _, session = trained
    edit(crafted)
    out = refused(["evaluate", str(crafted)], names)
    assert "weights_only" not in out  # torch's advice to load a pickle anyway is not repeated
    refused(["predict", str(crafted), str(session)], names)


def test_a_huge_bottleneck_is_refused_before_any_net_is_built(trained, crafted, monkeypatch):
    from saeda_model import nets

    VARIANTS_BY_ID["checkpoint-bottleneck-huge"](crafted)
    monkeypatch.setattr(nets.Encoder, "__init__", lambda *a, **k: pytest.fail("a net was built from the crafted config"))
    monkeypatch.setattr(nets.Decoder, "__init__", lambda *a, **k: pytest.fail("a net was built from the crafted config"))
    refused(["evaluate", str(crafted)], ["config.bottleneck"])


def test_weights_are_checked_before_the_nets_are_allocated(trained, crafted, monkeypatch):
    """A config within the limits but with weights of other shapes: the nets it
    describes are laid out on the meta device (no memory) and compared first."""
    from saeda_model import nets

    edit_checkpoint(setitem("config.bottleneck", 60_000))(crafted)
    built_on: list[torch.device] = []
    real = nets.Encoder.__init__

    def watch(self, cfg):
        built_on.append(torch.get_default_device())
        real(self, cfg)

    monkeypatch.setattr(nets.Encoder, "__init__", watch)
    refused(["evaluate", str(crafted)], ["model.pt", "weights", "60000"])
    assert built_on and all(d.type == "meta" for d in built_on)


def test_a_good_run_still_loads_after_the_checks(trained):
    _, run, session = trained
    assert runner.invoke(app, ["evaluate", str(run)]).exit_code == 0
    result = runner.invoke(app, ["predict", str(run), str(session)])
    assert result.exit_code == 0 and result.output.startswith("window")


# ---- train --out --------------------------------------------------------------------


def no_training(monkeypatch) -> None:
    import saeda_model.run

    monkeypatch.setattr(saeda_model.run, "decode_splits", lambda *a, **k: pytest.fail("trained before checking --out"))


def test_train_out_under_a_file_is_refused_before_training(trained, tmp_path, monkeypatch):
    ds, _, _ = trained
    (tmp_path / "a-file").write_text("x")
    no_training(monkeypatch)
    refused(["train", f"{ds}@1.0.0", *TRAIN, "--out", str(tmp_path / "a-file" / "run")], ["--out", "a-file"])


def test_train_out_in_a_read_only_folder_is_refused_before_training(trained, readonly, monkeypatch):
    ds, _, _ = trained
    _, seal = readonly
    locked = seal()
    no_training(monkeypatch)
    refused(["train", f"{ds}@1.0.0", *TRAIN, "--out", str(locked / "run")], ["--out", locked.name])


def test_train_out_holding_other_files_is_refused_before_training(trained, tmp_path, monkeypatch):
    ds, _, _ = trained
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("mine")
    no_training(monkeypatch)
    refused(["train", f"{ds}@1.0.0", *TRAIN, "--out", str(tmp_path / "busy")], ["--out", "busy", "not empty"])
    assert (tmp_path / "busy" / "notes.txt").read_text() == "mine"


def test_a_run_folder_appears_only_when_complete(trained, tmp_path, monkeypatch):
    """While the run is written its folder has a temporary name; a failure (or a kill)
    leaves nothing under the final name, and no temporary folder on failure."""
    import saeda_model.metrics

    ds, _, _ = trained
    out = tmp_path / "runs" / "r1"
    seen: list[bool] = []

    def fail_while_writing(*args, **kwargs):
        seen.append(out.exists())
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(saeda_model.metrics, "write_predictions", fail_while_writing)
    refused(["train", f"{ds}@1.0.0", *TRAIN, "--out", str(out)], ["--out", "r1", "No space left"], after_progress=True)
    assert seen == [False] and not out.exists()
    assert list((tmp_path / "runs").iterdir()) == []


def test_a_complete_run_into_an_empty_existing_folder(trained, tmp_path):
    ds, _, _ = trained
    out = tmp_path / "empty"
    out.mkdir()
    result = runner.invoke(app, ["train", f"{ds}@1.0.0", *TRAIN, "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert {"config.json", "model.pt", "metrics.json"} <= {p.name for p in out.iterdir()}
    assert [p.name for p in tmp_path.iterdir()] == ["empty"]  # no temporary folder left beside it


# ---- model.pt records: checked in the zip's directory before torch reads them (issue 20 part 5)

EXTRA = 128 << 20  # bytes of the tensor a crafted checkpoint adds


def with_extra_tensor(run: Path, nbytes: int = EXTRA) -> None:
    edit_checkpoint(setitem(("weights", "extra"), torch.zeros(nbytes, dtype=torch.uint8)))(run)


def rezipped_deflated(run: Path) -> None:
    with zipfile.ZipFile(run / "model.pt") as z:
        records = [(info.filename, z.read(info)) for info in z.infolist()]
    with zipfile.ZipFile(run / "model.pt", "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in records:
            z.writestr(name, data)


@pytest.fixture(scope="module")
def refusal_peak(trained, tmp_path_factory) -> int:
    """Peak memory of `evaluate` refusing a run whose checkpoint adds a one-byte tensor: the
    same refusal as the crafted runs below, without the bytes that make them bombs."""
    run = tmp_path_factory.mktemp("small-extra") / "run"
    shutil.copytree(trained[1], run)
    with_extra_tensor(run, 1)
    result, peak = saeda_peak_rss(["evaluate", run])
    assert result.returncode == 2 and "'extra'" in result.stderr, result.stderr
    return peak


def test_a_checkpoint_with_compressed_records_is_refused_before_torch_inflates_them(crafted, refusal_peak):
    with_extra_tensor(crafted)
    rezipped_deflated(crafted)
    assert (crafted / "model.pt").stat().st_size < EXTRA // 64
    result, peak = saeda_peak_rss(["evaluate", crafted])
    assert result.returncode == 2 and result.stderr.count("\n") == 1 and "Traceback" not in result.stderr, result.stderr
    assert "model.pt" in result.stderr and "compressed" in result.stderr, result.stderr
    assert peak < refusal_peak + EXTRA // 4, (peak >> 20, refusal_peak >> 20)  # before: + 128 MiB (1.86 MB around 1 GiB: 1.46 GB)


def test_a_checkpoint_with_an_extra_tensor_is_refused_without_reading_it(crafted, refusal_peak):
    with_extra_tensor(crafted)
    result, peak = saeda_peak_rss(["evaluate", crafted])
    assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
    assert "model.pt" in result.stderr and "'extra'" in result.stderr, result.stderr
    assert peak < refusal_peak + EXTRA // 4, (peak >> 20, refusal_peak >> 20)  # the records are mapped, not read


def test_a_checkpoint_whose_pickle_is_over_its_limit_is_refused_unread(crafted):
    edit_checkpoint(setitem(("history", "padding"), "x" * (MAX_PICKLE_BYTES + 1)))(crafted)
    refused(["evaluate", str(crafted)], ["model.pt", "data.pkl", "MiB"])


# ---- predict --live: the rig's values and a sensor that hardly sends (issue 20 part 5)


def radar_rig(folder: Path, fps: float, extra: str = "") -> Path:
    rig = folder / "rig.toml"
    rig.write_text(f'name = "probe"\n[sensors.radar]\ndriver = "simulated"\nfps = {fps}\n{extra}')
    return rig


@pytest.mark.timing
def test_predict_live_keeps_its_deadline_when_the_sensor_sends_nothing(trained, tmp_path):
    """A simulated radar at 0.001 fps sends its first frame, then none for 1000 s: the stream
    ends at --duration plus the grace for a late first frame, with one line saying why."""
    _, run, _ = trained
    began = time.monotonic()
    result = subprocess.run(
        [SAEDA, "predict", str(run), "--live", "--rig", str(radar_rig(tmp_path, 0.001)), "--duration", "2"],
        capture_output=True,
        text=True,
        timeout=120,
    )  # before: no end until the next frame, 1000 s later
    elapsed = time.monotonic() - began
    assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
    assert "sensors.radar" in result.stderr and "no window" in result.stderr and "1 frame(s)" in result.stderr, result.stderr
    assert elapsed < 2 + GRACE_S + 60, elapsed  # startup (torch, the run) beside the 7 s the stream may take


def test_predict_live_refuses_a_rig_frame_it_cannot_hold_before_allocating_it(trained, tmp_path):
    _, run, _ = trained
    rig = radar_rig(tmp_path, 8, "shape = [100000, 100000]\n")  # 38.8 GiB of renderer banks before
    _, peak = traced_peak(
        lambda: refused(["predict", str(run), "--live", "--rig", str(rig), "--duration", "2"], ["sensors.radar", "[100000, 100000]"])
    )
    assert peak < 64 << 20, peak


def test_evaluate_refuses_a_version_of_other_frame_shapes_though_its_images_are_resized(trained, tmp_path):
    """The run resizes its images (--size 8x8), which made radar frames of 6x9 fit a model
    trained on 6x10 (another arena: the same pixel is another place), and they were scored."""
    from dataset_helpers import build_dataset as build_with_other_frames  # radar 6x9, lidar 6x16

    other, _ = build_with_other_frames(tmp_path, ["tiles", "thick_carpet", "wet_tiles"], 40.0)
    refused(["evaluate", str(trained[1]), "--dataset", f"{other}@1.0.0"], ["sensor 'radar'", "6x9", "6x10"])
