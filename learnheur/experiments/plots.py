"""Figures of the paper's experiment (matplotlib, drawn off-screen to PNG files)."""

from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["plot_explored", "plot_losses", "plot_map_panels", "plot_metric_vs_eps", "plot_search_pair"]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _read_curves(run: Path) -> list[dict[str, float]]:
    with open(run / "curves.csv") as fh:
        return [{k: float(v) for k, v in row.items() if v not in ("", None)} for row in csv.DictReader(fh)]


def plot_losses(
    runs: Mapping[str, Path], out: Path, constant: Mapping[str, float | None] | None = None
) -> None:
    """Train and test loss against step for each training run (the paper's training figure)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    for (label, run), color in zip(runs.items(), ["tab:blue", "tab:orange", "tab:green", "tab:red"]):
        rows = _read_curves(Path(run))
        steps = [r["step"] for r in rows]
        ax.plot(steps, [r["train_loss"] for r in rows], color=color, label=f"{label} train")
        if rows and "test_loss" in rows[0]:
            ax.plot(steps, [r["test_loss"] for r in rows], color=color, ls="--", label=f"{label} test")
        if constant and constant.get(label) is not None:
            ax.axhline(constant[label], color=color, ls=":", lw=1, label=f"{label} best constant (test)")
    ax.set_xlabel("training step")
    ax.set_ylabel("asymmetric loss (cost units)")
    ax.set_yscale("log")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)


def plot_metric_vs_eps(rows: Sequence[Mapping[str, Any]], metric: str, ylabel: str, out: Path) -> None:
    """``metric`` of every heuristic against eps (the paper's path-length and explored-nodes figures)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    names = list(dict.fromkeys(r["heuristic"] for r in rows))
    for name in names:
        mine = [r for r in rows if r["heuristic"] == name]
        ax.plot([r["eps"] for r in mine], [r[metric] for r in mine], marker="o", label=name)
    ax.set_xlabel("eps")
    ax.set_ylabel(ylabel)
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)


def _draw_map(
    ax, occupancy: np.ndarray, cells: Sequence[tuple[int, int]], start, goal, title: str, path=None
) -> None:
    img = np.where(occupancy, 0.15, 1.0)[..., None].repeat(3, axis=2)
    # States of a map-shaped domain begin with their (row, col) cell (DomainSpecs.map_shaped).
    for s in cells:
        img[s[0], s[1]] = (0.55, 0.75, 1.0)
    if path:
        for s in path:
            img[s[0], s[1]] = (1.0, 0.8, 0.2)
    ax.imshow(img, interpolation="nearest")
    ax.plot(start[1], start[0], "o", color="tab:green", ms=7)
    ax.plot(goal[1], goal[0], "*", color="tab:red", ms=10)
    ax.set_title(title, fontsize=9)
    ax.set_xticks([])
    ax.set_yticks([])


def plot_map_panels(
    occupancy, start, goal, panels: Sequence[tuple[str, Sequence, Sequence | None]], out: Path
) -> None:
    """Side-by-side maps, each ``(title, highlighted cells, path or None)``."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 4.2), squeeze=False)
    for ax, (title, cells, path) in zip(axes[0], panels):
        _draw_map(ax, occupancy, cells, start, goal, title, path)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)


def plot_search_pair(
    occupancy, start, goal, left: tuple[str, Any], right: tuple[str, Any], out: Path
) -> None:
    """Closed nodes of two searches on one scenario (the paper's h_adm vs h_PHS figure)."""
    panels = [
        (f"{label}: {r.expanded} expanded, cost {r.cost:g}", list(r.closed), r.path)
        for label, r in (left, right)
    ]
    plot_map_panels(occupancy, start, goal, panels, out)


def plot_explored(
    occupancy, start, goal, left: tuple[str, Sequence], right: tuple[str, Sequence], out: Path
) -> None:
    """States labelled by two explorers on one scenario (the paper's vanilla vs PHS figure)."""
    panels = [(f"{label}: {len(states)} labelled states", states, None) for label, states in (left, right)]
    plot_map_panels(occupancy, start, goal, panels, out)
