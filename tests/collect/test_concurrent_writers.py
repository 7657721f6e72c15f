"""Many processes writing one dataset or one session folder at once: all succeed or fail cleanly, nothing is lost.

Real concurrent `saeda` processes (one per writer), started together; datasets in a
folder (writers take turns on a file lock) and on S3 (Icechunk's conditional commits:
the loser of a race re-applies its change to the new head).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from dataset_helpers import build_dataset, make_session

from saeda_collect.dataset import open_version
from saeda_collect.labels.session_store import load_session_labels
from saeda_collect.session.reader import Session

SAEDA = str(Path(sys.executable).with_name("saeda"))
WRITERS = 8


def run_all(commands: list[list[str]]) -> list[subprocess.CompletedProcess]:
    procs = [subprocess.Popen([SAEDA, *map(str, c)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for c in commands]
    out = []
    for proc, command in zip(procs, commands, strict=True):
        stdout, stderr = proc.communicate(timeout=300)
        out.append(subprocess.CompletedProcess(command, proc.returncode, stdout, stderr))
    return out


@pytest.mark.slow
def test_eight_concurrent_adds_and_two_taggers_lose_nothing(tmp_path, dataset_at):
    ds, _ = build_dataset(tmp_path, ["tiles"], 12.0, tag=None, at=dataset_at("ds"))
    labels = ["wooden_floor", "thin_carpet", "thick_carpet", "leather", "wet_wooden_floor", "wet_tiles", "wet_leather", "tiles"]
    sessions = [make_session(tmp_path / "new", label, 12.0, seed=100 + i) for i, label in enumerate(labels[:WRITERS])]
    results = run_all([["dataset", "add", ds, s] for s in sessions])
    assert all(r.returncode == 0 for r in results), [r.stderr[-500:] for r in results if r.returncode]
    assert {Session(s).session_id for s in sessions} <= set(open_version(str(ds)).sessions())
    assert len(open_version(str(ds)).sessions()) == WRITERS + 1

    taggers = run_all([["dataset", "tag", ds, "1.0.0", "-m", f"tagger {i}"] for i in range(2)])
    assert sorted(r.returncode for r in taggers) == [0, 2]
    refused = next(r for r in taggers if r.returncode)
    assert "already exists" in refused.stderr and "Traceback" not in refused.stderr
    assert len(open_version(f"{ds}@1.0.0").sessions()) == WRITERS + 1


@pytest.mark.slow
def test_concurrent_label_sets_on_one_dataset_all_land_and_a_real_conflict_names_its_window(tmp_path, dataset_at):
    ds, _ = build_dataset(tmp_path, ["tiles"], 40.0, tag=None, at=dataset_at("ds"))
    sid = open_version(ds).sessions()[0]
    disjoint = [["label", "set", ds, "--session", sid, "--window", w, "--label", "leather", "--annotator", f"a{w}"] for w in range(WRITERS)]
    clash = [
        ["label", "set", ds, "--session", sid, "--window", 10, "--label", label, "--annotator", label]
        for label in ("wet_tiles", "thin_carpet")
    ]
    results = run_all(disjoint + clash)
    assert all(r.returncode == 0 for r in results[:WRITERS]), [r.stderr[-500:] for r in results[:WRITERS] if r.returncode]
    state = open_version(ds).labels(sid)
    assert {w: state.label(w) for w in range(WRITERS)} == {w: "leather" for w in range(WRITERS)}
    codes = sorted(r.returncode for r in results[WRITERS:])
    window_10 = [c for c in state.history if c.window == 10]
    if codes == [0, 2]:  # they overlapped: the later one found the other's label and applied nothing
        refused = next(r for r in results[WRITERS:] if r.returncode)
        assert "window 10" in refused.stderr and "by another writer meanwhile" in refused.stderr and "Traceback" not in refused.stderr
        assert len(window_10) == 1
    else:  # one ran after the other had finished: both applied, in order
        assert codes == [0, 0] and len(window_10) == 2
    assert len(state.history) == WRITERS + len(window_10) and state.label(10) == window_10[-1].new


@pytest.mark.slow
def test_concurrent_label_sets_on_one_session_folder_all_land(tmp_path):
    session = make_session(tmp_path, "tiles", 40.0)
    results = run_all([["label", "set", session, "--window", w, "--label", "leather", "--annotator", f"a{w}"] for w in range(WRITERS)])
    assert all(r.returncode == 0 for r in results), [r.stderr[-500:] for r in results if r.returncode]
    state = load_session_labels(Session(session))
    assert state.overrides == {w: "leather" for w in range(WRITERS)} and len(state.history) == WRITERS


@pytest.mark.slow
def test_a_real_conflict_fails_the_later_writer_naming_the_window_and_keeps_the_rest(tmp_path):
    session = make_session(tmp_path, "tiles", 40.0)
    results = run_all(
        [["label", "set", session, "--window", 3, "--label", label, "--annotator", label] for label in ("leather", "wet_tiles")]
    )
    codes = sorted(r.returncode for r in results)
    state = load_session_labels(Session(session))
    if codes == [0, 2]:  # the two overlapped: the later one saw the other's label
        refused = next(r for r in results if r.returncode)
        assert "window 3" in refused.stderr and "by another writer meanwhile" in refused.stderr
        assert len(state.history) == 1
    else:  # one ran after the other had finished: both applied, in order
        assert codes == [0, 0] and len(state.history) == 2
    assert state.overrides[3] == state.history[-1].new


@pytest.mark.slow
def test_concurrent_inits_of_one_s3_prefix_one_wins_and_the_others_say_so(s3_env):
    """4 inits with --length 4/5/6/7, in rounds: two printed "created dataset" and the
    --length 7 curator's setting was lost (stored: 5), or one gave a ConflictError traceback."""
    lengths = (4, 5, 6, 7)
    for _ in range(3):
        target = f"s3://{s3_env.new_bucket()}/floor"
        results = run_all([["dataset", "init", target, "--task", "floor", "--length", n] for n in lengths])
        winners = [n for n, r in zip(lengths, results, strict=True) if r.returncode == 0]
        assert len(winners) == 1, [(r.returncode, r.stdout, r.stderr) for r in results]
        for r in results:
            if r.returncode != 0:
                assert r.returncode == 2 and "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
                assert target in r.stderr and ("another `dataset init`" in r.stderr or "already holds a dataset" in r.stderr), r.stderr
        assert open_version(target).window_params.length_s == winners[0]  # the winner's setting is the one stored
