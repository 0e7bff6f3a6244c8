"""report.md: the two orders as measured, beside the paper's, with intervals and tests.

Pure: `render_report` is a function of the rows and the run's options. It reports what
the run found; where the run and the paper disagree it says so.
"""

from __future__ import annotations

import itertools
import json
from collections.abc import Sequence
from typing import Any

from chaincatch.experiment.plan import PAPER_CHAIN_ORDER, PAPER_ESCAPEE_ORDER
from chaincatch.experiment.results import Row
from chaincatch.experiment.stats import (
    CHAIN,
    CONFIDENCE,
    ESCAPEE,
    Level,
    PairTest,
    agrees,
    cell_table,
    concordant_pairs,
    levels,
    neighbour_tests,
    paired_test,
    worst_first,
)

ALPHA = 0.05
WHAT = {
    ESCAPEE: (
        "Escapee strategies",
        "a longer Tc is better for the escapees, so the order is by mean Tc ascending",
    ),
    CHAIN: (
        "Chain methods",
        "a shorter Tc is better for the chain, so the order is by mean Tc descending",
    ),
}


def render_report(
    rows: Sequence[Row],
    run: dict[str, Any],
    escapees: Sequence[str],
    chains: Sequence[str],
    max_steps: int,
    planned: int,
) -> str:
    parts = [
        "# Experiment report\n",
        incomplete_notice(len(rows), planned),
        summary_section(rows, escapees, chains),
        run_section(rows, run, max_steps),
        factor_section(rows, ESCAPEE, escapees, PAPER_ESCAPEE_ORDER),
        factor_section(rows, CHAIN, chains, PAPER_CHAIN_ORDER),
        catch_by_section(rows, escapees, chains),
        method_note(max_steps),
    ]
    return "\n".join(parts)


def incomplete_notice(done: int, planned: int) -> str:
    if done >= planned:
        return ""
    return (
        f"**INCOMPLETE RUN: {done} of its {planned} games are done.** Everything below is "
        "over those games only; a strategy's per-experiment mean then averages over the "
        "games present, which may not be the same for every strategy. Rerun the same "
        "command to complete it.\n"
    )


def summary_section(rows: Sequence[Row], escapees: Sequence[str], chains: Sequence[str]) -> str:
    """Two lines: each measured order and how far it agrees with the paper's."""
    lines = ["## Summary\n"]
    for factor, names, paper in (
        (ESCAPEE, escapees, PAPER_ESCAPEE_ORDER),
        (CHAIN, chains, PAPER_CHAIN_ORDER),
    ):
        measured = [lv.name for lv in worst_first(levels(rows, factor, names), factor)]
        ours = [n for n in paper if n in names]
        same, pairs = concordant_pairs(measured, ours)
        verdict = "the same as the paper's" if measured == ours else "not the paper's"
        tests = neighbour_tests(rows, factor, measured)
        significant = sum(t.p_value < ALPHA for t in tests)
        lines.append(
            f"- {WHAT[factor][0]}, measured `{' < '.join(measured)}`: {verdict} "
            f"(paper `{' < '.join(ours)}`); {same} of {pairs} pairs ranked the paper's way; "
            f"{significant} of its {len(tests)} neighbouring pairs differ significantly at 5 %."
        )
    return "\n".join(lines) + "\n"


def run_section(rows: Sequence[Row], run: dict[str, Any], max_steps: int) -> str:
    finished = sum(r["finished"] for r in rows)
    experiments = len({r["experiment"] for r in rows})
    wall = sum(r["wall_time"] for r in rows)
    return (
        "## The run\n\n"
        f"{len(rows)} games in {experiments} experiments; {finished} finished "
        f"({pct(finished / len(rows) if rows else 0.0)}) within {max_steps} cycles. "
        f"Game time summed over games: {wall:.0f} s.\n\n"
        "Options (run.json):\n\n```json\n" + json.dumps(run, indent=2) + "\n```\n"
    )


def factor_section(
    rows: Sequence[Row], factor: str, names: Sequence[str], paper: Sequence[str]
) -> str:
    title, meaning = WHAT[factor]
    found = levels(rows, factor, names)
    order = worst_first(found, factor)
    measured = [lv.name for lv in order]
    lines = [
        f"## {title}\n",
        f"Worst performer first; {meaning}.\n",
        f"- measured: `{' < '.join(measured)}`",
        f"- paper:    `{' < '.join(n for n in paper if n in names)}`\n",
        levels_table(order),
        "Neighbouring pairs of the measured order (paired by experiment):\n",
        tests_table(neighbour_tests(rows, factor, measured)),
        agreement(rows, factor, found, paper, measured),
    ]
    return "\n".join(lines)


def levels_table(order: Sequence[Level]) -> str:
    level = int(CONFIDENCE * 100)
    lines = [
        f"| rank | strategy | mean Tc | {level} % CI (bootstrap) | std | finished |",
        "|---|---|---|---|---|---|",
    ]
    for rank, lv in enumerate(order, start=1):
        c = lv.cell
        lines.append(
            f"| {rank} | {lv.name} | {c.mean:.1f} | {lv.ci[0]:.1f} – {lv.ci[1]:.1f} | "
            f"{c.std:.1f} | {c.finished}/{c.games} ({pct(c.fraction_finished)}) |"
        )
    return "\n".join(lines) + "\n"


def tests_table(tests: Sequence[PairTest]) -> str:
    lines = [
        "| pair | mean ΔTc (first − second) | 95 % CI | experiments | p (sign-flip) | at 5 % |",
        "|---|---|---|---|---|---|",
    ]
    for t in tests:
        lines.append(
            f"| {t.first} vs {t.second} | {t.mean_difference:+.1f} | "
            f"{t.ci[0]:+.1f} – {t.ci[1]:+.1f} | {t.experiments} | {p_text(t.p_value)} | "
            f"{'significant' if t.p_value < ALPHA else 'not significant'} |"
        )
    return "\n".join(lines) + "\n"


def agreement(
    rows: Sequence[Row],
    factor: str,
    found: Sequence[Level],
    paper: Sequence[str],
    measured: Sequence[str],
) -> str:
    """Each neighbouring pair of the paper's order: does the run rank it the same way?"""
    by_name = {lv.name: lv for lv in found}
    ours = [n for n in paper if n in by_name]
    same, pairs = concordant_pairs(measured, ours)
    lines = [
        "Against the paper's order (each neighbouring pair of it, paper's worse one first):\n",
        "| paper says | mean Tc | run | p (sign-flip) |",
        "|---|---|---|---|",
    ]
    for a, b in itertools.pairwise(ours):
        ok = agrees(by_name[a], by_name[b], factor)
        t = paired_test(rows, factor, a, b)
        verdict = ("agrees" if ok else "DISAGREES") + (
            ", significant" if t.p_value < ALPHA else ", not significant"
        )
        lines.append(
            f"| {a} < {b} | {by_name[a].cell.mean:.1f} vs {by_name[b].cell.mean:.1f} | "
            f"{verdict} | {p_text(t.p_value)} |"
        )
    identical = list(measured) == ours
    lines.append(
        f"\nThe measured order {'is identical to' if identical else 'differs from'} the "
        f"paper's; it ranks {same} of the {pairs} pairs of strategies the paper's way.\n"
    )
    return "\n".join(lines)


def catch_by_section(rows: Sequence[Row], escapees: Sequence[str], chains: Sequence[str]) -> str:
    """The paper: catch by any member (case 2) beats catch by the ends (case 1) in every cell."""
    cells = cell_table(rows, chains, escapees)
    strategies = [s for s in ("tagging", "variance") if {f"{s}-ends", f"{s}-any"} <= set(chains)]
    if not strategies:
        return ""
    lines = [
        "## Catch by any member (case 2) against catch by the ends (case 1)\n",
        "The paper: Tc in case 2 is less than in case 1 for both chain strategies against all "
        "five escapee strategies. Mean Tc, ends vs any:\n",
        "| escapee | " + " | ".join(strategies) + " |",
        "|---" * (len(strategies) + 1) + "|",
    ]
    faster = 0
    for e in escapees:
        texts = []
        for s in strategies:
            ends, anyone = cells[(f"{s}-ends", e)].mean, cells[(f"{s}-any", e)].mean
            faster += anyone < ends
            texts.append(
                f"{ends:.1f} vs {anyone:.1f} ({'any faster' if anyone < ends else 'not faster'})"
            )
        lines.append(f"| {e} | " + " | ".join(texts) + " |")
    total = len(escapees) * len(strategies)
    lines.append(
        f"\nCase 2 is faster in {faster} of {total} cells"
        + (": as the paper says.\n" if faster == total else ": the paper says all.\n")
    )
    return "\n".join(lines)


def method_note(max_steps: int) -> str:
    return (
        "## How these numbers are made\n\n"
        f"- Tc is censored: an unfinished game counts as Tc = {max_steps}. Means of groups "
        "with unfinished games are lower bounds, and differences between such groups are "
        "shrunk towards zero (two games that both hit the cap differ by 0). Read the "
        "fraction finished beside each mean.\n"
        "- A strategy's per-experiment mean Tc averages its games in that experiment over "
        "the other factor's strategies; every combination plays the same start.\n"
        f"- {int(CONFIDENCE * 100)} % intervals: percentile bootstrap over experiments "
        "(10 000 resamples, fixed seed).\n"
        "- Test: paired sign-flip permutation test of the per-experiment differences, "
        "two-sided (exact up to 16 experiments, else 20 000 random sign flips, fixed seed). "
        f"Four tests per order: with a Bonferroni correction the threshold would be "
        f"{ALPHA / 4:.4f} instead of {ALPHA}.\n"
        "- Nothing is adjusted: the numbers are those of results.csv.\n"
    )


def pct(x: float) -> str:
    return f"{100 * x:.0f} %"


def p_text(p: float) -> str:
    return "< 0.0001" if p < 0.0001 else f"{p:.4f}"
