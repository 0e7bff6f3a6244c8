"""Plots of Tc against the number of agents, one per chain method, as in the paper's figures.

A line per escapee strategy (the paper's colours: naive orange, k-circle green, k-circle
with rotation blue, sliding slope red, random purple) and the mean over the escapee
strategies in grey; the game-over cap is a dotted line, since unfinished games sit on it.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # before pyplot: no display here
import matplotlib.pyplot as plt
import numpy as np

from chaincatch.experiment.results import Row
from chaincatch.experiment.stats import CHAIN, level_of

COLOURS = {
    "naive": "tab:orange",
    "k-circle": "tab:green",
    "k-circle-rotation": "tab:blue",
    "sliding-slope": "tab:red",
    "random": "tab:purple",
}


def series(rows: Sequence[Row], chain: str, escapee: str) -> tuple[list[int], list[int]]:
    """(agents, Tc) of one combination, in experiment order."""
    picked = sorted(
        (r for r in rows if level_of(r, CHAIN) == chain and r["escapee"] == escapee),
        key=lambda r: (r["agents"], r["experiment"]),
    )
    return [r["agents"] for r in picked], [r["tc"] for r in picked]


def mean_series(rows: Sequence[Row], chain: str) -> tuple[list[int], list[float]]:
    """(agents, mean Tc over the escapee strategies) per experiment."""
    by_experiment: dict[int, list[Row]] = {}
    for r in rows:
        if level_of(r, CHAIN) == chain:
            by_experiment.setdefault(r["experiment"], []).append(r)
    points = sorted(
        (group[0]["agents"], float(np.mean([r["tc"] for r in group])))
        for group in by_experiment.values()
    )
    return [a for a, _ in points], [t for _, t in points]


def plot_chain(
    rows: Sequence[Row], chain: str, escapees: Sequence[str], max_steps: int, path: Path
) -> None:
    fig, ax = plt.subplots(figsize=(9, 4.5), dpi=110)
    for escapee in escapees:
        x, y = series(rows, chain, escapee)
        ax.plot(x, y, marker=".", lw=1.2, color=COLOURS.get(escapee), label=escapee)
    x, m = mean_series(rows, chain)
    ax.plot(x, m, color="grey", lw=2.5, alpha=0.8, label="mean")
    ax.axhline(max_steps, color="black", ls=":", lw=1, label=f"game over ({max_steps})")
    ax.set_xlabel("number of agents n")
    ax.set_ylabel("Tc (cycles)")
    ax.set_title(f"Escapees' strategies against chain {chain}")
    ax.set_ylim(0, max_steps * 1.05)
    ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5))
    ax.grid(alpha=0.3)
    fig.tight_layout()
    tmp = path.with_name(f".{path.name}.tmp")  # whole or not at all
    fig.savefig(tmp, format="png")
    plt.close(fig)
    os.replace(tmp, path)


def plot_name(chain: str) -> str:
    return f"tc-vs-agents-{chain}.png"
