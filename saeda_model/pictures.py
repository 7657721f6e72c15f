"""Pictures of a run and of a sweep (matplotlib, Agg backend: no display needed).

- confusion_matrix.png: counts, rows truth, columns prediction (classification);
  predictions.png for regression (prediction vs truth).
- tsne.png: the target test windows before adaptation (their input images) and
  after (the method's target bottleneck features), coloured by class, as in the
  paper's figure; sklearn's TSNE, seeded.
- curve pictures for `saeda sweep`: score vs labelled windows per class.
"""

from __future__ import annotations

import textwrap
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from sklearn.manifold import TSNE

CONFUSION, REGRESSION, TSNE_FILE = "confusion_matrix.png", "predictions.png", "tsne.png"


def _titled(context: str, line: str) -> str:
    """A picture's title: what it shows (method, direction, version), then its figures."""
    return f"{textwrap.fill(context, 48)}\n{line}" if context else line  # a long dataset path wraps, not clips


def confusion_picture(path: Path, metrics: dict[str, Any], context: str = "") -> None:
    cm, labels = np.asarray(metrics["confusion_matrix"]), metrics["labels"]
    fig, ax = plt.subplots(figsize=(1.0 + 0.7 * len(labels), 0.8 + 0.6 * len(labels)))
    ax.imshow(cm, cmap="Blues")
    ax.set_xticks(range(len(labels)), labels, rotation=45, ha="right")
    ax.set_yticks(range(len(labels)), labels)
    for (i, j), v in np.ndenumerate(cm):
        ax.text(j, i, str(v), ha="center", va="center", color="white" if v > cm.max() / 2 else "black")
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title(_titled(context, f"accuracy {metrics['accuracy']:.3f}, macro F1 {metrics['macro_f1']:.3f}"), fontsize=10)
    _save(fig, path)


def regression_picture(path: Path, y_true: np.ndarray, y_pred: np.ndarray, metrics: dict[str, Any], context: str = "") -> None:
    fig, ax = plt.subplots(figsize=(4.5, 4.5))
    ax.scatter(y_true, y_pred, s=12, alpha=0.6)
    lo, hi = float(np.min(y_true)), float(np.max(y_true))
    ax.plot([lo, hi], [lo, hi], "k--", lw=1)
    ax.set_xlabel("true")
    ax.set_ylabel("predicted")
    ax.set_title(_titled(context, f"R^2 {metrics['r2']:.3f}, MAE {metrics['mae']:.2f}"), fontsize=10)
    _save(fig, path)


MIN_DISTINCT = 4  # t-SNE of fewer distinct points says nothing (and its PCA start divides by 0)


def degenerate(features: np.ndarray) -> str | None:
    """Why (N, D) features cannot be embedded (constant, too few distinct rows), or None."""
    x = np.asarray(features, dtype=np.float64).reshape(len(features), -1)
    if not np.all(np.isfinite(x)):
        return "features hold NaN or inf"
    distinct = len(np.unique(np.round(x, 9), axis=0)) if len(x) else 0
    if distinct < MIN_DISTINCT:
        return f"only {distinct} distinct feature vector(s) among {len(x)} windows (a collapsed model or constant inputs)"
    return None


def embed_2d(features: np.ndarray, seed: int = 0) -> np.ndarray:
    """2-D t-SNE of (N, D) features that `degenerate` accepts (perplexity kept below N)."""
    x = np.asarray(features, dtype=np.float64).reshape(len(features), -1)
    n = len(x)
    tsne = TSNE(n_components=2, perplexity=float(min(30, max(2, (n - 1) // 3))), init="pca", random_state=seed)
    return tsne.fit_transform(x)


def tsne_picture(
    path: Path, before: np.ndarray, after: np.ndarray, labels: np.ndarray, titles: tuple[str, str], seed: int = 0, suptitle: str = ""
) -> None:
    """Side by side t-SNE of the same windows' features before and after adaptation;
    a degenerate panel (see `degenerate`) is drawn as a note instead."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.5))
    numeric = np.issubdtype(np.asarray(labels).dtype, np.number)
    for ax, feats, title in zip(axes, (before, after), titles, strict=True):
        ax.set_title(title, fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
        why = degenerate(feats)
        if why is not None:
            ax.text(0.5, 0.5, textwrap.fill(f"no t-SNE: {why}", 40), ha="center", va="center", fontsize=9, transform=ax.transAxes)
            continue
        xy = embed_2d(feats, seed)
        if numeric:
            points = ax.scatter(xy[:, 0], xy[:, 1], c=labels, s=10, cmap="viridis")
            fig.colorbar(points, ax=ax)
        else:
            for lab in sorted(set(labels.tolist())):
                sel = labels == lab
                ax.scatter(xy[sel, 0], xy[sel, 1], s=10, label=lab)
    drawn = [ax for ax in axes[::-1] if ax.get_legend_handles_labels()[0]]  # the "after" panel, else "before"
    if not numeric and drawn:
        drawn[0].legend(fontsize=7, loc="best")
    if suptitle:
        fig.suptitle(suptitle, fontsize=10)
    _save(fig, path)


def run_pictures(
    out: Path, problem: str, name: str, data: Any, y_pred: np.ndarray, features: np.ndarray, metrics: dict[str, Any], context: str = ""
) -> None:
    """The pictures of one run folder (see the module docstring) from its test predictions
    and target features; `context` names the method, direction and dataset version."""
    if problem == "classification":
        confusion_picture(out / CONFUSION, metrics, context)
    else:
        regression_picture(out / REGRESSION, data.y_test, y_pred, metrics, context)
    titles = ("target test windows before adaptation (inputs)", f"after: {name} target features")
    tsne_picture(out / TSNE_FILE, data.x_test, features, np.asarray(data.y_test), titles, suptitle=context)


TITLE_CHARS_PER_INCH = 9  # DejaVu Sans at 11 pt averages about 6.5 pt a character: 11 an inch, with a margin


def curve_picture(path: Path, rows: list[dict[str, Any]], metric_name: str, title: str) -> None:
    """Score vs labelled windows per class, one line per method with a +-std band,
    one panel per direction. rows: {direction, method, budget, mean, std}."""
    directions = sorted({r["direction"] for r in rows})
    fig, axes = plt.subplots(1, len(directions), figsize=(5.5 * len(directions), 4.2), squeeze=False)
    for ax, direction in zip(axes[0], directions, strict=True):
        for method in sorted({r["method"] for r in rows if r["direction"] == direction}):
            pts = sorted((r["budget"], r["mean"], r["std"]) for r in rows if r["direction"] == direction and r["method"] == method)
            b, m, s = (np.array(v, dtype=float) for v in zip(*pts, strict=True))
            ax.plot(b, m, marker="o", label=method)
            ax.fill_between(b, m - s, m + s, alpha=0.2)
        budgets = sorted({r["budget"] for r in rows if r["direction"] == direction})
        if min(budgets) > 0:  # budget 0 is "every label": no place on a log axis
            ax.set_xscale("log")
        ax.set_xticks(budgets, [str(b) if b else "all" for b in budgets])
        ax.minorticks_off()
        ax.set_xlabel("labelled target windows per class")
        ax.set_ylabel(metric_name)
        ax.set_title(direction)
        ax.legend(fontsize=8)
    fig.suptitle(textwrap.fill(title, int(TITLE_CHARS_PER_INCH * fig.get_figwidth())), fontsize=11)  # a long dataset path wraps
    _save(fig, path)


def _save(fig: Any, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
