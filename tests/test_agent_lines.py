"""An agent's lines for the person at its host (agent/lines.py): each line written is read
back by its own pattern into what it was written from, as deploy/robot_host.py reads it."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from chaincatch.agent.lines import (
    NEXT_GAME,
    WAITING,
    Over,
    Seated,
    agent_line,
    next_game_text,
    over_text,
    read_agent_line,
    read_over,
    read_seated,
    seated_text,
    waiting_text,
)
from chaincatch.agent.node import Seat, over_line
from chaincatch.protocol.messages import GameOverMsg
from chaincatch.protocol.params import make_params
from chaincatch.protocol.state import ROLE_NAMES

names = st.from_regex(r"[A-Za-z0-9_.-]{1,64}", fullmatch=True)  # a robot's or a game's
coordinates = st.integers(0, 1 << 16)
cycles = st.integers(0, 1 << 31)
free_text = st.text(st.characters(blacklist_categories=("Cc", "Cs")), max_size=80)


@given(names, free_text)
def test_an_agent_line_gives_back_its_robot_and_text(name: str, text: str) -> None:
    assert read_agent_line(agent_line(name, text)) == (name, text)


@given(names, st.integers(0, 10_000), st.sampled_from(sorted(ROLE_NAMES)), coordinates, coordinates)
def test_a_seated_line_gives_back_its_seat(
    game: str, robot: int, role: str, x: int, y: int
) -> None:
    text = seated_text(game, robot, role, x, y)
    assert read_seated(text) == Seated(game, robot, role, f"{x}, {y}")
    assert read_over(text) is None and not text.startswith(WAITING)


@given(names, cycles, free_text.filter(lambda how: ";" not in how), free_text)
def test_a_game_over_line_gives_back_its_game_cycle_end_and_fate(
    game: str, cycle: int, how: str, fate: str
) -> None:
    text = over_text(game, cycle, how, fate)
    assert read_over(text) == Over(game, cycle, how, fate)
    assert read_seated(text) is None


@given(names, st.floats(0, 1e6), st.sampled_from(["until Ctrl-C", "of 60"]))
def test_the_waits_are_told_apart(game: str, seconds: float, limit: str) -> None:
    waiting, next_game = waiting_text(game, seconds, limit), next_game_text(game)
    assert waiting.startswith(WAITING) and not waiting.startswith(NEXT_GAME)
    assert next_game.startswith(NEXT_GAME) and next_game.startswith(WAITING)


@given(st.booleans(), st.integers(1, 3000), st.integers(0, 2))
def test_the_agents_game_over_line_is_read_back(finished: bool, cycle: int, caught: int) -> None:
    params = make_params(agents=3, seed=1)
    seat = Seat(1, "t", params, ("fb1", "fb2", "fb3"))
    catches = [{"step": 7, "by": 0, "caught": caught}] if caught else []
    over = GameOverMsg("lab", cycle, {"finished": finished, "catches": catches}, False)
    read = read_over(over_line(over, seat))
    assert read is not None and (read.game, read.cycle) == ("lab", cycle)
    assert read.how == f"{'finished' if finished else 'not finished'}, {len(catches)} catch(es)"
    assert read.fate == ("fb2 caught at cycle 7 by fb1" if caught == 1 else "fb2 never caught")
