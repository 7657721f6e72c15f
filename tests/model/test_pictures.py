"""Run pictures on degenerate inputs, and the collapse warnings a run reports."""

from pathlib import Path

import numpy as np
import pytest

import saeda_model.pictures as pictures
from saeda_model.diagnostics import collapse_warnings


def test_constant_features_are_drawn_as_a_note_and_never_reach_tsne(tmp_path: Path, monkeypatch):
    labels = np.repeat(np.array(["tiles", "leather"]), 6)
    before = np.random.default_rng(0).normal(size=(12, 2, 4, 4))
    assert pictures.degenerate(np.zeros((12, 100))).startswith("only 1 distinct feature vector")
    assert pictures.degenerate(np.full((5, 3), np.nan)) == "features hold NaN or inf"
    assert pictures.degenerate(before) is None
    calls = []
    monkeypatch.setattr(pictures, "embed_2d", lambda features, seed=0: calls.append(len(features)) or np.zeros((len(features), 2)))
    pictures.tsne_picture(tmp_path / "t.png", before, np.zeros((12, 100)), labels, ("before", "after"))
    assert calls == [12]  # only the healthy panel is embedded
    assert (tmp_path / "t.png").read_bytes()[:4] == b"\x89PNG"


def test_collapse_warnings_name_one_predicted_class_and_read_no_features():
    """Most bottleneck units constant is no collapse: healthy runs keep 60-76% of their
    ReLU units at 0 over the test windows (docs/decisions.md, D-16)."""
    assert collapse_warnings("classification", np.array(["tiles"] * 6)) == [
        "collapsed: the model predicts 'tiles' for every one of 6 test windows"
    ]
    assert collapse_warnings("regression", np.full(4, 23.1))[0].startswith("collapsed: the model predicts 23.1")
    assert collapse_warnings("classification", np.array(["tiles", "leather"] * 3)) == []


@pytest.mark.parametrize("n", [4, 12])
@pytest.mark.slow
def test_tsne_runs_on_few_distinct_windows(n):
    x = np.random.default_rng(n).normal(size=(n, 5))
    assert pictures.embed_2d(x).shape == (n, 2)
