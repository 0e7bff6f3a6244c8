"""The statistics of a run: pure functions over results.csv rows.

Tc is censored: a game that did not finish counts as Tc = max_steps, so every mean here of
a group with unfinished games is a lower bound of the true mean, and a difference between
two such groups is shrunk towards zero. The fraction finished is reported beside each
mean for that reason.

Comparisons are paired by experiment (every combination plays the same start): for a
strategy, its per-experiment mean Tc averages the games of that experiment over the
other factor's strategies. Confidence intervals bootstrap these per-experiment means
(resampling experiments); the test of two strategies is a paired sign-flip permutation
test of their per-experiment differences (exact up to 16 experiments).
"""

from __future__ import annotations

import itertools
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from chaincatch.experiment.plan import chain_label
from chaincatch.experiment.results import Row

ESCAPEE = "escapee"
CHAIN = "chain"
BOOTSTRAP_RESAMPLES = 10_000
PERMUTATIONS = 20_000
EXACT_UP_TO = 16
CONFIDENCE = 0.95


@dataclass(frozen=True)
class Cell:
    """Tc of a group of games: mean and standard deviation (unfinished at max_steps)."""

    games: int
    finished: int
    mean: float
    std: float  # sample standard deviation; 0 for a single game

    @property
    def fraction_finished(self) -> float:
        return self.finished / self.games if self.games else 0.0


@dataclass(frozen=True)
class Level:
    """One strategy over the whole run, with a bootstrap interval of its mean Tc."""

    name: str
    cell: Cell
    ci: tuple[float, float]


@dataclass(frozen=True)
class PairTest:
    """Paired comparison of two strategies: mean of (Tc first - Tc second) per experiment."""

    first: str
    second: str
    experiments: int
    mean_difference: float
    ci: tuple[float, float]
    p_value: float


def level_of(row: Row, factor: str) -> str:
    """The strategy of a row for `factor`: its escapee strategy or its chain method."""
    return row["escapee"] if factor == ESCAPEE else chain_label(row["chain"], row["catch_by"])


def summarize(rows: Iterable[Row]) -> Cell:
    rows = list(rows)
    tcs = np.array([r["tc"] for r in rows], dtype=float)
    if tcs.size == 0:
        return Cell(0, 0, float("nan"), float("nan"))
    std = float(tcs.std(ddof=1)) if tcs.size > 1 else 0.0
    return Cell(tcs.size, sum(r["finished"] for r in rows), float(tcs.mean()), std)


def cell_table(
    rows: Sequence[Row], chains: Sequence[str], escapees: Sequence[str]
) -> dict[tuple[str, str], Cell]:
    """(chain method, escapee strategy) -> the Tc of that combination's games."""
    groups: dict[tuple[str, str], list[Row]] = defaultdict(list)
    for r in rows:
        groups[(level_of(r, CHAIN), r["escapee"])].append(r)
    return {(c, e): summarize(groups[(c, e)]) for c in chains for e in escapees}


def per_experiment(rows: Sequence[Row], factor: str, name: str) -> dict[int, float]:
    """Experiment -> mean Tc of the strategy `name`'s games in that experiment."""
    groups: dict[int, list[int]] = defaultdict(list)
    for r in rows:
        if level_of(r, factor) == name:
            groups[r["experiment"]].append(r["tc"])
    return {k: float(np.mean(v)) for k, v in sorted(groups.items())}


def bootstrap_ci(values: Sequence[float], seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean of `values`."""
    data = np.asarray(values, dtype=float)
    if data.size < 2:
        m = float(data.mean()) if data.size else float("nan")
        return (m, m)
    rng = np.random.default_rng(seed)
    means = data[rng.integers(0, data.size, (BOOTSTRAP_RESAMPLES, data.size))].mean(axis=1)
    tail = (1 - CONFIDENCE) / 2 * 100
    lo, hi = np.percentile(means, [tail, 100 - tail])
    return (float(lo), float(hi))


def sign_flip_p(differences: Sequence[float], seed: int = 0) -> float:
    """Two-sided p of a paired sign-flip permutation test of mean(differences) = 0."""
    d = np.asarray(differences, dtype=float)
    if d.size == 0 or not np.any(d):
        return 1.0
    observed = abs(d.mean())
    if d.size <= EXACT_UP_TO:
        signs = np.array(list(itertools.product((1.0, -1.0), repeat=d.size)))
        stats = np.abs(signs @ d) / d.size
        return float(np.mean(stats >= observed * (1 - 1e-12)))
    rng = np.random.default_rng(seed)
    signs = rng.choice((1.0, -1.0), size=(PERMUTATIONS, d.size))
    stats = np.abs(signs @ d) / d.size
    return float((np.sum(stats >= observed * (1 - 1e-12)) + 1) / (PERMUTATIONS + 1))


def levels(rows: Sequence[Row], factor: str, names: Sequence[str]) -> list[Level]:
    """Each strategy's Tc over the run, with a bootstrap interval over experiments."""
    out = []
    for name in names:
        cell = summarize(r for r in rows if level_of(r, factor) == name)
        ci = bootstrap_ci(list(per_experiment(rows, factor, name).values()))
        out.append(Level(name, cell, ci))
    return out


def worst_first(found: Sequence[Level], factor: str) -> list[Level]:
    """The measured order, worst performer first, as the paper writes its orders.

    Escapees want a long Tc (ascending Tc); the chain wants a short one (descending Tc).
    Equal means keep the given order.
    """
    sign = 1.0 if factor == ESCAPEE else -1.0
    return sorted(found, key=lambda lv: sign * lv.cell.mean)


def paired_test(rows: Sequence[Row], factor: str, first: str, second: str) -> PairTest:
    """Compare two strategies over the experiments where both were played."""
    a = per_experiment(rows, factor, first)
    b = per_experiment(rows, factor, second)
    common = sorted(set(a) & set(b))
    d = [a[k] - b[k] for k in common]
    mean = float(np.mean(d)) if d else float("nan")
    return PairTest(first, second, len(common), mean, bootstrap_ci(d), sign_flip_p(d))


def neighbour_tests(rows: Sequence[Row], factor: str, order: Sequence[str]) -> list[PairTest]:
    """A paired test for each neighbouring pair of an order."""
    return [paired_test(rows, factor, a, b) for a, b in itertools.pairwise(order)]


def agrees(first: Level, second: Level, factor: str) -> bool:
    """Does the run rank `first` below (worse than) `second`, as a worst-first order says?"""
    if factor == ESCAPEE:
        return first.cell.mean < second.cell.mean
    return first.cell.mean > second.cell.mean


def concordant_pairs(measured: Sequence[str], reference: Sequence[str]) -> tuple[int, int]:
    """How many of the pairs of `reference` the measured order ranks the same way, of how many."""
    common = [n for n in reference if n in measured]
    position = {n: i for i, n in enumerate(measured)}
    pairs = list(itertools.combinations(common, 2))
    return sum(position[a] < position[b] for a, b in pairs), len(pairs)
