"""The paper's results table: mean ± std of Tc, chain methods as rows, escapees as columns.

Pure renderers. A cell where no game finished shows ">max_steps" (">3000"), as the paper
does; every cell also gives how many of its games finished, since unfinished games count
as Tc = max_steps and so censor the mean.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence

from chaincatch.experiment.stats import Cell


def cell_text(cell: Cell, max_steps: int) -> str:
    """One table.md cell: `1234.5 ± 67.8 (19/20)` or `>3000 (0/20)`."""
    if cell.games == 0:
        return "–"
    done = f"({cell.finished}/{cell.games})"
    if cell.finished == 0:
        return f">{max_steps} {done}"
    return f"{cell.mean:.1f} ± {cell.std:.1f} {done}"


def render_markdown(
    cells: dict[tuple[str, str], Cell],
    chains: Sequence[str],
    escapees: Sequence[str],
    max_steps: int,
) -> str:
    head = "| chain \\ escapee | " + " | ".join(escapees) + " |"
    rule = "|---" * (len(escapees) + 1) + "|"
    body = [
        f"| {c} | " + " | ".join(cell_text(cells[(c, e)], max_steps) for e in escapees) + " |"
        for c in chains
    ]
    note = (
        f"\nMean ± standard deviation of Tc (cycles); in brackets the games that finished of "
        f"those played. An unfinished game counts as Tc = {max_steps}, so a mean with "
        f"unfinished games is a lower bound; >{max_steps}: no game of that cell finished.\n"
    )
    return "\n".join([head, rule, *body]) + "\n" + note


CSV_FIELDS = ("mean", "std", "finished", "games", "fraction_finished")


def render_csv(
    cells: dict[tuple[str, str], Cell],
    chains: Sequence[str],
    escapees: Sequence[str],
    max_steps: int,
) -> str:
    """Wide table.csv: one row per chain method, five columns per escapee strategy."""
    buf = io.StringIO()
    out = csv.writer(buf, lineterminator="\n")
    out.writerow(["chain", *(f"{e} {f}" for e in escapees for f in CSV_FIELDS)])
    for c in chains:
        out.writerow([c, *(v for e in escapees for v in csv_cell(cells[(c, e)], max_steps))])
    return buf.getvalue()


def csv_cell(cell: Cell, max_steps: int) -> list[str]:
    if cell.games and cell.finished == 0:
        mean, std = f">{max_steps}", ""
    else:
        mean, std = repr(cell.mean), repr(cell.std)
    return [mean, std, str(cell.finished), str(cell.games), repr(cell.fraction_finished)]
