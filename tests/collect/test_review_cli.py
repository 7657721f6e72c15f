"""`saeda review` through CliRunner: files, the annotator's loop with `saeda label set`, datasets, packs."""

from __future__ import annotations

import pytest
from review_sessions import make_session, read_rrd
from typer.testing import CliRunner

from saeda_collect.cli.main import app

pytestmark = pytest.mark.slow  # module fixtures train or start processes: not in the fast lane

runner = CliRunner()


def _run(*args):
    return runner.invoke(app, [str(a) for a in args])


def _lane_states(rrd):
    rec = read_rrd(rrd)
    return {k: rec[f"windows/lane{k}"].values("StateChange:state") for k in (0, 1)}, rec


def test_review_writes_a_file_and_says_how_to_open_it(tmp_path):
    session = make_session(tmp_path)
    out = tmp_path / "r.rrd"
    result = _run("review", session, "--out", out, "--window", 1)
    assert result.exit_code == 0, result.output
    assert f"wrote {out} (204 lidar, 96 radar frames, 3 windows)" in result.output and f"rerun {out}" in result.output
    rec = read_rrd(out)
    assert {"radar/image", "lidar/image", "windows/lane0", "windows/lane1", "pairing/status"} <= set(rec)


def test_annotator_loop_review_label_review(tmp_path):
    session = make_session(tmp_path)
    assert _run("review", session, "--out", tmp_path / "before.rrd").exit_code == 0
    lanes, rec = _lane_states(tmp_path / "before.rrd")
    assert lanes == {0: ["w0 tiles", "", "w2 tiles", ""], 1: ["w1 tiles", ""]}
    # The annotator scrubs to 4 s, reads "window 1" off the window panel, and relabels it by id...
    under_cursor = rec["windows/current"].values("TextDocument:text")[2]  # the panel from 4 s
    assert "`saeda label set TARGET --window 1 --label CLASS`" in under_cursor and "| **1** (here) | 3.000 .. 8.000 |" in under_cursor
    assert _run("label", "set", session, "--window", 1, "--label", "wet_tiles", "--annotator", "ana", "--note", "puddle").exit_code == 0
    # ...and window 2 by the time range read off the timeline.
    assert _run("label", "set", session, "--from", 6, "--to", 11, "--label", "leather", "--annotator", "bo").exit_code == 0
    assert _run("review", session, "--out", tmp_path / "after.rrd").exit_code == 0
    lanes, rec = _lane_states(tmp_path / "after.rrd")
    assert lanes == {0: ["w0 tiles", "", "w2 leather", ""], 1: ["w1 wet_tiles", ""]}
    table = rec["windows/table"].static["TextDocument:text"][0]
    assert "| 1 | 3.000 | 8.000 | wet_tiles | ok | tiles -> wet_tiles by ana at " in table
    assert "| 2 | 6.000 | 11.000 | leather | ok | tiles -> leather by bo at " in table


def test_spawn_without_a_display_is_one_line_error(tmp_path, monkeypatch):
    for var in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"):
        monkeypatch.delenv(var, raising=False)
    session = make_session(tmp_path, seconds=6)
    result = _run("review", session, "--spawn")
    assert result.exit_code == 2
    assert result.output.startswith("error: no display for the Rerun viewer") and result.output.count("\n") == 1
    both = _run("review", session, "--spawn", "--out", tmp_path / "x.rrd")
    assert both.exit_code == 2 and "not both" in both.output


def test_spawn_whose_viewer_never_listens_is_one_line_error(tmp_path, monkeypatch):
    import socket

    import rerun as rr

    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.setattr(rr.RecordingStream, "spawn", lambda self, **kwargs: None)  # a viewer that dies at start
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # free once closed: nothing listens there
    result = _run("review", make_session(tmp_path, seconds=6), "--spawn", "--port", port)
    assert result.exit_code == 2
    assert (
        result.output
        == f"error: the Rerun viewer did not start listening on port {port}; write a file instead with `--out review.rrd` and open it where there is a screen: `rerun review.rrd`\n"
    )


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--window", 7], "window 7 does not exist; ids run 0..2"),
        (["--session", "other-id"], "not 'other-id'"),
        (["--slop-ms", -1], "--slop-ms -1.0 must be >= 0"),
    ],
)
def test_bad_options_name_the_value(tmp_path, args, message):
    session = make_session(tmp_path)
    result = _run("review", session, "--out", tmp_path / "x.rrd", *args)
    assert result.exit_code == 2 and message in result.output and not (tmp_path / "x.rrd").exists()


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """A released dataset (1.0.0) of a clean tiles session and a leather session with a lidar unplug, and its pack."""
    from saeda_collect.dataset import add_sessions, init_dataset, tag_version
    from saeda_collect.dataset.pack import pack_version

    root = tmp_path_factory.mktemp("ds")
    tiles = make_session(root / "sessions", label="tiles")
    leather = make_session(root / "sessions", label="leather", lidar_gap=(4.0, 5.5))
    init_dataset(root / "ds", "floor")
    add_sessions(root / "ds", [tiles, leather])
    tag_version(root / "ds", "1.0.0", "first")
    pack = root / "floor-1.0.0.zarr.zip"
    pack_version(f"{root / 'ds'}@1.0.0", pack)
    return root, {"tiles": tiles.name, "leather": leather.name}, pack


def test_dataset_version_shows_first_session_and_lists_others(dataset):
    root, ids, _ = dataset
    out = root / "first.rrd"
    result = _run("review", f"{root / 'ds'}@1.0.0", "--out", out)
    assert result.exit_code == 0, result.output
    first, other = sorted(ids.values())
    assert f"showing {first}; other sessions (pick with --session ID):" in result.output
    label = "tiles" if other == ids["tiles"] else "leather"
    assert f"  {other} ({label})" in result.output
    rec = read_rrd(out)
    assert f"## {first}" in rec["session/summary"].static["TextDocument:text"][0]
    assert len(rec["lidar/image"].rows["session_time"]) == (204 if first == ids["tiles"] else 204 - 26)


def test_dataset_label_picks_the_session_and_shows_its_gap(dataset):
    root, ids, pack = dataset
    for target in (f"{root / 'ds'}@1.0.0", pack):
        out = root / "leather.rrd"
        result = _run("review", target, "--label", "leather", "--out", out, "--force")  # the second target replaces the first .rrd
        assert result.exit_code == 0, result.output
        rec = read_rrd(out)
        assert f"## {ids['leather']}" in rec["session/summary"].static["TextDocument:text"][0]
        assert rec["gaps/lidar"].values("StateChange:state") == ["lidar gap: unplugged", ""]
        assert rec["windows/lane0"].values("StateChange:state")[0] == "w0 leather [LOW QUALITY]"
        assert len(rec["lidar/image"].rows["session_time"]) == 204 - 26  # 4.0 .. 5.5 s missing at 17 fps
    missing = _run("review", f"{root / 'ds'}@1.0.0", "--session", "nope", "--out", root / "n.rrd")
    assert missing.exit_code == 2 and "no session 'nope'" in missing.output
