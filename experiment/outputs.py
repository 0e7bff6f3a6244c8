"""Writing a finished run's outputs: table.md, table.csv, report.md and the plots.

Every file is written whole or not at all (temporary file, then rename), so an
interrupted run never leaves a half-written output; they are remade from results.csv
each time the run completes.
"""

from __future__ import annotations

from pathlib import Path

from chaincatch.experiment.plan import Plan
from chaincatch.experiment.plots import plot_chain, plot_name
from chaincatch.experiment.report import incomplete_notice, render_report
from chaincatch.experiment.results import Row, write_atomic
from chaincatch.experiment.runner import game_params
from chaincatch.experiment.stats import cell_table
from chaincatch.experiment.table import render_csv, render_markdown


def write_outputs(out: Path, plan: Plan, rows: list[Row]) -> None:
    max_steps = game_params(plan.games()[0], plan).max_steps
    cells = cell_table(rows, plan.chains, plan.escapees)
    notice = incomplete_notice(len(rows), len(plan.games()))
    table = render_markdown(cells, plan.chains, plan.escapees, max_steps)
    write_atomic(out / "table.md", f"{notice}\n{table}" if notice else table)
    write_atomic(out / "table.csv", render_csv(cells, plan.chains, plan.escapees, max_steps))
    report = render_report(
        rows, plan.identity(), plan.escapees, plan.chains, max_steps, len(plan.games())
    )
    write_atomic(out / "report.md", report)
    for chain in plan.chains:
        plot_chain(rows, chain, plan.escapees, max_steps, out / plot_name(chain))
