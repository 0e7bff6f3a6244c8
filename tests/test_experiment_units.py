"""The experiment's pure parts: its plan, results.csv lines, statistics and table."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from chaincatch.errors import ConfigError
from chaincatch.experiment.plan import (
    CHAIN_METHODS,
    Plan,
    agent_counts,
    experiment_seed,
    parse_agents,
    parse_names,
)
from chaincatch.experiment.results import (
    COLUMNS,
    Row,
    format_line,
    header_line,
    load_results,
    parse_line,
    parse_results,
    render_results,
)
from chaincatch.experiment.stats import (
    CHAIN,
    ESCAPEE,
    Level,
    bootstrap_ci,
    cell_table,
    concordant_pairs,
    levels,
    sign_flip_p,
    summarize,
    worst_first,
)
from chaincatch.experiment.table import cell_text


def row(
    experiment: int = 0,
    escapee: str = "naive",
    chain: str = "tagging",
    catch_by: str = "ends",
    tc: int = 100,
    finished: bool = True,
) -> Row:
    return {
        "experiment": experiment,
        "agents": 3 + experiment,
        "seed": 7,
        "escapee": escapee,
        "chain": chain,
        "catch_by": catch_by,
        "tc": tc,
        "finished": finished,
        "catches": 2,
        "rejected_catches": 0,
        "wall_time": 0.25,
    }


# --- plan -------------------------------------------------------------------------------


def test_paper_run_is_2500_games_over_3_to_100_agents() -> None:
    games = Plan().games()
    assert len(games) == 2500
    counts = sorted({g.agents for g in games})
    assert counts[0] == 3 and counts[-1] == 100


def test_every_combination_of_an_experiment_plays_the_same_start() -> None:
    games = Plan(experiments=4).games()
    for i in range(4):
        mine = [g for g in games if g.experiment == i]
        assert len(mine) == 25
        assert len({(g.agents, g.seed) for g in mine}) == 1
    assert len({g.seed for g in games}) == 4


def test_agent_counts_are_evenly_spread_and_rounded() -> None:
    assert agent_counts(3, 100, 100)[:3] == [3, 4, 5]
    assert agent_counts(3, 100, 5) == [3, 27, 52, 76, 100]
    assert agent_counts(10, 10, 3) == [10, 10, 10]
    assert agent_counts(3, 100, 1) == [3]


def test_experiment_seeds_differ_between_run_seeds() -> None:
    assert experiment_seed(0, 1) != experiment_seed(1, 0)
    assert experiment_seed(0, 1) == experiment_seed(0, 1)


@pytest.mark.parametrize("text", ["5:3", "x", "1:4", "3:4:5", ""])
def test_bad_agent_ranges_are_refused(text: str) -> None:
    with pytest.raises(ConfigError):
        parse_agents(text)


def test_single_agent_count() -> None:
    assert parse_agents("12") == (12, 12)


def test_strategy_lists() -> None:
    known = tuple(CHAIN_METHODS)
    assert parse_names(None, known, "--chains") == known
    assert parse_names("tagging-any, random", known, "--chains") == ("tagging-any", "random")
    with pytest.raises(ConfigError, match="unknown 'tagging'"):
        parse_names("tagging", known, "--chains")
    with pytest.raises(ConfigError):
        parse_names("random,random", known, "--chains")


# --- results.csv -----------------------------------------------------------------------

rows_strategy = st.builds(
    row,
    experiment=st.integers(0, 99),
    escapee=st.sampled_from(["random", "naive", "k-circle"]),
    tc=st.integers(1, 3000),
    finished=st.booleans(),
)


@given(st.lists(rows_strategy, max_size=5))
def test_results_round_trip(rows: list[Row]) -> None:
    parsed, clean = parse_results(render_results(rows))
    assert clean and parsed == rows


@given(st.lists(rows_strategy, min_size=1, max_size=4), st.data())
def test_a_torn_last_line_is_dropped(rows: list[Row], data: st.DataObject) -> None:
    text = render_results(rows)
    cut = data.draw(st.integers(len(header_line()), len(text) - 1))
    parsed, clean = parse_results(text[:cut])
    whole_lines = text[:cut].count("\n") - 1  # the header's newline is in every cut
    assert parsed == rows[:whole_lines]
    assert clean == text[:cut].endswith("\n")


def test_load_rewrites_a_torn_file(tmp_path: Path) -> None:
    path = tmp_path / "results.csv"
    text = render_results([row(0), row(1)])
    path.write_text(text[:-7])
    assert load_results(path) == [row(0)]
    assert path.read_text() == render_results([row(0)])


def test_a_bad_line_in_the_middle_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "results.csv"
    path.write_text(header_line() + "garbage\n" + format_line(row()))
    with pytest.raises(ConfigError, match="line 2"):
        load_results(path)


def test_line_fields() -> None:
    assert parse_line(format_line(row())) == row()
    assert header_line().strip().split(",") == list(COLUMNS)


# --- statistics and table --------------------------------------------------------------


def test_sign_flip_exact() -> None:
    # 3 positive differences: only all-plus and all-minus reach the observed mean.
    assert sign_flip_p([1.0, 2.0, 3.0]) == pytest.approx(2 / 8)
    assert sign_flip_p([0.0, 0.0]) == 1.0
    assert sign_flip_p([5.0] * 30) < 0.001


def test_bootstrap_contains_the_mean_and_is_repeatable() -> None:
    values = [10.0, 12.0, 9.0, 30.0, 11.0]
    lo, hi = bootstrap_ci(values)
    assert lo <= sum(values) / 5 <= hi
    assert bootstrap_ci(values) == (lo, hi)


def test_cells_group_by_chain_method_and_escapee() -> None:
    rows = [
        row(0, "naive", "tagging", "any", tc=10),
        row(1, "naive", "tagging", "any", tc=20),
        row(0, "naive", "tagging", "ends", tc=3000, finished=False),
    ]
    cells = cell_table(rows, ["tagging-any", "tagging-ends"], ["naive"])
    assert cells[("tagging-any", "naive")].mean == 15.0
    assert cells[("tagging-ends", "naive")].finished == 0
    assert cell_text(cells[("tagging-ends", "naive")], 3000) == ">3000 (0/1)"
    assert cell_text(cells[("tagging-any", "naive")], 3000).startswith("15.0 ± 7.1 (2/2)")


def test_orders_are_worst_first() -> None:
    rows = [row(0, "naive", tc=50), row(0, "k-circle", tc=90)]
    esc = worst_first(levels(rows, ESCAPEE, ["k-circle", "naive"]), ESCAPEE)
    assert [lv.name for lv in esc] == ["naive", "k-circle"]
    slow = Level("random", summarize([row(tc=900)]), (0.0, 0.0))
    fast = Level("tagging-any", summarize([row(tc=100)]), (0.0, 0.0))
    assert [lv.name for lv in worst_first([fast, slow], CHAIN)] == ["random", "tagging-any"]


def test_concordant_pairs() -> None:
    assert concordant_pairs(["a", "b", "c"], ["a", "b", "c"]) == (3, 3)
    assert concordant_pairs(["b", "a", "c"], ["a", "b", "c"]) == (2, 3)
