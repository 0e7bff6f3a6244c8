"""The coordinator and agent loops, in threads, over the in-memory transport and over Zenoh.

Each test runs once per transport (habit 6): "memory" is the twin of transport.py,
"zenoh" is real sessions on 127.0.0.1 (a peer coordinator listening, client agents).
The game must be the one `simulate` plays, cycle for cycle.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from process_cases import wait_for

from chaincatch.agent.node import AgentSettings, run_agent
from chaincatch.coordinator.engine import simulate, start_game
from chaincatch.coordinator.hardware import HardwareSettings
from chaincatch.coordinator.node import CoordinatorSettings, run_coordinator
from chaincatch.coordinator.rules import Cycle
from chaincatch.coordinator.trace import step_line
from chaincatch.protocol import keys
from chaincatch.protocol.messages import (
    CycleGoal,
    EventsMsg,
    GameStart,
    MoveMsg,
    MovesReport,
    decode,
    encode,
    kind_of,
)
from chaincatch.protocol.params import CATCH_BY, CHAIN_STRATEGIES, ESCAPEE_STRATEGIES, make_params
from chaincatch.protocol.transport import Inbox, MemoryBus, Received, Stop, Transport

Factory = Callable[[str], Transport]  # role ("coordinator" or a robot name) -> transport


@contextmanager
def memory_network() -> Iterator[Factory]:
    bus = MemoryBus()
    yield lambda who: bus.transport()


@contextmanager
def zenoh_network() -> Iterator[Factory]:
    from chaincatch.deploy.processes import free_port
    from chaincatch.protocol.zconfig import ZenohOptions, build_config
    from chaincatch.protocol.zenoh_transport import ZenohTransport

    endpoint = f"tcp/127.0.0.1:{free_port()}"

    def factory(who: str) -> Transport:
        if who == "coordinator":
            return ZenohTransport.open(build_config(ZenohOptions(listen=(endpoint,))))
        return ZenohTransport.open(build_config(ZenohOptions(connect=(endpoint,))), 5.0)

    yield factory


NETWORKS = {"memory": memory_network, "zenoh": zenoh_network}


class AgentThread:
    """One agent loop in a thread, with its own transport and inbox."""

    def __init__(self, network: Factory, game: str, name: str, **extra: Any) -> None:
        self.inbox: Inbox = queue.SimpleQueue()
        self.transport = network(name)
        self.settings = AgentSettings(game, name, join_timeout=10.0, **extra)
        self.code: int | None = None
        self.thread = threading.Thread(target=self._run, name=name, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        with self.transport:
            self.code = run_agent(self.transport, self.inbox, self.settings)

    def stop(self) -> int | None:
        self.inbox.put(Stop("test"))
        self.thread.join(timeout=10)
        assert not self.thread.is_alive(), f"agent {self.settings.name} did not stop"
        return self.code


def play_threads(
    network: Factory,
    params: Any,
    game: str = "t1",
    on_cycle: Callable[[Cycle], None] | None = None,
    **coord: Any,
) -> Any:
    start = start_game(params)
    settings = CoordinatorSettings(game, join_timeout=20.0, **coord)
    inbox: Inbox = queue.SimpleQueue()
    with ExitStack() as stack:
        transport = stack.enter_context(network("coordinator"))
        agents = [AgentThread(network, game, name) for name in start.names]
        outcome = run_coordinator(transport, inbox, start, settings, on_cycle=on_cycle)
        codes = [a.stop() for a in agents]
    return outcome, codes


@pytest.fixture(params=sorted(NETWORKS))
def network(request: pytest.FixtureRequest) -> Iterator[Factory]:
    with NETWORKS[request.param]() as factory:
        yield factory


def simulated_steps(params: Any) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    steps: list[dict[str, Any]] = []
    result = simulate(params, on_cycle=lambda c: steps.append(step_line(c)))
    return result, steps


@pytest.mark.parametrize(
    "given",
    [
        {"seed": 1},
        {"seed": 2, "escapee": "naive", "chain": "variance", "catch_by": "any"},
        {"seed": 3, "escapee": "random", "chain": "random"},
    ],
)
def test_threads_play_the_simulated_game(network: Factory, given: dict[str, Any]) -> None:
    params = make_params(agents=5, width=24, height=24, max_steps=60, **given)
    steps: list[dict[str, Any]] = []
    outcome, codes = play_threads(network, params, on_cycle=lambda c: steps.append(step_line(c)))
    expected_result, expected_steps = simulated_steps(params)
    assert steps == expected_steps
    assert outcome.result == expected_result
    assert not outcome.aborted
    assert codes == [0] * params.agents


def test_a_foreign_and_a_stale_move_are_counted_not_fatal(network: Factory) -> None:
    params = make_params(agents=3, width=16, height=16, max_steps=5, seed=4)
    game = "t2"
    rogues: list[Transport] = []  # opened once the coordinator listens

    def on_cycle(cycle: Cycle) -> None:
        if not rogues:
            rogues.append(network("rogue"))
        step = cycle.state.step
        names = cycle.state.names
        forged = encode(MoveMsg(game, step + 1, 1, "forged", 3, 3))
        rogues[0].publish(keys.move(game, names[1]), forged)
        rogues[0].publish(keys.move(game, names[2]), b"\x93not a move")

    try:
        outcome, codes = play_threads(network, params, game=game, on_cycle=on_cycle)
    finally:
        for rogue in rogues:
            rogue.close()
    assert outcome.result == simulated_steps(params)[0]
    assert outcome.rejected.get("foreign", 0) >= 1
    assert outcome.rejected.get("malformed", 0) >= 1
    assert codes == [0, 0, 0]


def test_a_robot_that_never_joins_is_named(network: Factory) -> None:
    from chaincatch.errors import GameError

    params = make_params(agents=3, width=16, height=16, max_steps=5)
    start = start_game(params)
    inbox: Inbox = queue.SimpleQueue()
    with network("coordinator") as transport:
        agents = [AgentThread(network, "t3", name) for name in start.names[:2]]
        with pytest.raises(GameError, match="robot-2"):
            run_coordinator(transport, inbox, start, CoordinatorSettings("t3", join_timeout=1.5))
        assert all(a.stop() == 0 for a in agents)


def test_a_robot_that_cannot_play_the_strategy_declines_and_the_coordinator_says_why(
    network: Factory, caplog: pytest.LogCaptureFixture
) -> None:
    from chaincatch.errors import GameError, StrategyError

    start = start_game(make_params(agents=3, width=16, height=16, max_steps=5))
    inbox: Inbox = queue.SimpleQueue()
    refused: list[StrategyError] = []

    def lacking() -> None:  # robot-2's agent, without the plugin that the game names
        settings = AgentSettings("t7", "robot-2", join_timeout=10.0, escapee="no_such_module:f")
        with network("robot-2") as mine:
            try:
                run_agent(mine, queue.SimpleQueue(), settings)
            except StrategyError as exc:  # what `chaincatch agent` prints, exit 2
                refused.append(exc)

    with network("coordinator") as transport, caplog.at_level("WARNING"):
        agents = [AgentThread(network, "t7", name) for name in start.names[:2]]
        thread = threading.Thread(target=lacking)
        thread.start()
        with pytest.raises(GameError) as raised:
            run_coordinator(transport, inbox, start, CoordinatorSettings("t7", join_timeout=3.0))
        assert all(a.stop() == 0 for a in agents)
        thread.join(10)
    assert refused and "cannot take its seat" in str(refused[0])
    said = str(raised.value)
    assert "robot-2 (declined: robot 'robot-2' cannot take its seat: strategy" in said
    assert "no_such_module" in said and "needs the strategy where its agent runs" in said
    assert "robot robot-2 declined its seat" in caplog.text  # at once, not only at the end


def test_a_decline_on_another_robots_key_or_for_a_seated_robot_changes_nothing() -> None:
    from chaincatch.protocol.messages import SeatDeclined

    bus = MemoryBus()
    params = make_params(agents=3, width=16, height=16, max_steps=5, seed=4)

    def on_cycle(cycle: Cycle) -> None:
        if cycle.state.step == 1:
            with bus.transport() as rogue:  # a decline for robot-1 on robot-0's key; one for
                no = encode(SeatDeclined("t8", "robot-1", "not me"))  # robot-2, who plays
                rogue.publish(keys.declined("t8", "robot-0"), no)
                rogue.publish(
                    keys.declined("t8", "robot-2"), encode(SeatDeclined("t8", "robot-2", "x"))
                )

    outcome, codes = play_threads(lambda who: bus.transport(), params, game="t8", on_cycle=on_cycle)
    assert outcome.result == simulated_steps(params)[0] and codes == [0, 0, 0]
    assert outcome.rejected == {"foreign": 1}


def test_missed_moves_are_stays_and_recorded(network: Factory) -> None:
    """A robot whose agent is gone: every cycle goes on without it, its moves missed."""
    params = make_params(agents=3, width=16, height=16, max_steps=4, seed=5)
    start = start_game(params)
    inbox: Inbox = queue.SimpleQueue()
    steps: list[dict[str, Any]] = []
    with network("coordinator") as transport:
        agents = [AgentThread(network, "t4", name) for name in start.names]

        def on_cycle(cycle: Cycle) -> None:
            steps.append(step_line(cycle))
            if cycle.state.step == 1:
                agents[2].stop()

        outcome = run_coordinator(transport, inbox, start, CoordinatorSettings("t4"), on_cycle)
        for a in agents[:2]:
            a.stop()
    missed = [s["missed"] for s in steps]
    first = missed.index([2])  # cycle 2 or 3: the state of cycle 2 may go out before the stop
    assert first in (1, 2)
    assert missed[:first] == [[]] * first and missed[first:] == [[2]] * (4 - first)
    assert np.array_equal(steps[-1]["positions"][2], steps[first - 1]["positions"][2])
    assert outcome.result["missed_moves"] >= 2


def fake_gateway(
    transport: Transport, game: str, goals: Inbox, spy: Inbox, seen: list[tuple[int, int]]
) -> None:
    """Answer every goal with "all done", noting (cycle, states published so far)."""
    transport.subscribe(keys.gateway_goal(game), goals)
    transport.announce(keys.gateway_alive(game))
    while not isinstance(event := goals.get(timeout=20), Stop):
        assert isinstance(event, Received)
        goal = decode(CycleGoal, event.payload, game)
        if not seen or seen[-1][0] != goal.step:  # a repeat of the goal needs no new note
            seen.append((goal.step, spy.qsize()))
        transport.publish(keys.gateway_done(game), encode(MovesReport(game, goal.step)))


def test_hardware_mode_waits_for_the_gateway_between_moves_and_the_next_state() -> None:
    """Each cycle's goal goes out before that cycle's next state, and the game is simulate's."""
    params = make_params(agents=3, width=16, height=16, max_steps=6, seed=6)
    bus = MemoryBus()
    spy = bus.transport()
    spy_inbox: Inbox = queue.SimpleQueue()
    spy.subscribe(keys.state("t5"), spy_inbox)
    seen: list[tuple[int, int]] = []  # (cycle, states published so far)
    goals: Inbox = queue.SimpleQueue()
    args = (bus.transport(), "t5", goals, spy_inbox, seen)
    thread = threading.Thread(target=fake_gateway, args=args)
    thread.start()
    try:
        outcome, codes = play_threads(
            lambda who: bus.transport(), params, game="t5", hardware=HardwareSettings(timeout=10)
        )
    finally:
        goals.put(Stop("test over"))
        thread.join(10)
    assert [step for step, _ in seen] == [1, 2, 3, 4, 5, 6]
    assert all(states == step for step, states in seen)  # the next state is not out yet
    assert outcome.result == simulated_steps(params)[0]
    assert outcome.robots is not None and outcome.robots.reported == 6
    assert codes == [0, 0, 0]


def test_a_gateway_that_arrives_mid_game_gets_the_robots_as_they_are_now() -> None:
    """The start answered after cycle 3: that cycle, every robot's cell and role then."""
    params = make_params(agents=4, width=16, height=16, max_steps=8, seed=2)
    bus = MemoryBus()
    late = bus.transport()
    events: Inbox = queue.SimpleQueue()
    late.subscribe(keys.events("t6"), events)
    answers: list[GameStart] = []

    def arrive_after_cycle_3() -> None:
        while isinstance(event := events.get(timeout=30), Received):
            kind, _ = kind_of(event.payload)
            if kind == EventsMsg.KIND and decode(EventsMsg, event.payload, "t6").cycle >= 3:
                (raw,) = late.ask(keys.start("t6"), b"", 10)
                answers.append(decode(GameStart, raw, "t6"))
                return

    thread = threading.Thread(target=arrive_after_cycle_3)
    thread.start()
    outcome, _ = play_threads(lambda who: bus.transport(), params, game="t6")
    thread.join(10)
    (start,) = answers
    result, steps = simulated_steps(params)
    assert outcome.result == result and 3 <= start.step <= result["steps"]
    then = steps[start.step - 1]
    assert [list(p) for p in start.positions] == then["positions"]
    assert list(start.roles) == then["roles"] and start.names == start_game(params).names


@settings(max_examples=8, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    agents=st.integers(2, 6),
    escapee=st.sampled_from(ESCAPEE_STRATEGIES),
    chain=st.sampled_from(CHAIN_STRATEGIES),
    catch_by=st.sampled_from(CATCH_BY),
)
def test_any_small_game_over_the_memory_transport_is_the_simulated_one(
    seed: int, agents: int, escapee: str, chain: str, catch_by: str
) -> None:
    params = make_params(
        agents=agents,
        width=18,
        height=18,
        max_steps=25,
        seed=seed,
        escapee=escapee,
        chain=chain,
        catch_by=catch_by,
    )
    steps: list[dict[str, Any]] = []
    bus = MemoryBus()
    outcome, codes = play_threads(
        lambda who: bus.transport(),
        params,
        game="h1",
        on_cycle=lambda c: steps.append(step_line(c)),
    )
    expected_result, expected_steps = simulated_steps(params)
    assert steps == expected_steps
    assert outcome.result == expected_result
    assert codes == [0] * agents


def test_a_join_asked_on_another_robots_key_gets_no_seat() -> None:
    """The router binds `join/<name>` to robot name's credential; the coordinator keeps it so."""
    from chaincatch.protocol.messages import JoinRequest

    start = start_game(make_params(agents=3, width=16, height=16, max_steps=5))
    bus = MemoryBus()
    inbox: Inbox = queue.SimpleQueue()
    outcomes: list[Any] = []

    def coordinate() -> None:
        settings = CoordinatorSettings("t6", join_timeout=30.0)
        outcomes.append(run_coordinator(bus.transport(), inbox, start, settings))

    thread = threading.Thread(target=coordinate)
    thread.start()
    with bus.transport() as rogue:
        request = encode(JoinRequest("t6", "robot-1"))
        wait_for(lambda: bus.queryables, "the coordinator to serve", 10, every=0.05)
        assert rogue.ask(keys.join("t6", "robot-0"), request, 5.0) == []
        assert len(rogue.ask(keys.join("t6", "robot-1"), request, 5.0)) == 1
    inbox.put(Stop("test"))
    thread.join(timeout=30)
    assert outcomes[0].rejected == {"foreign": 1}
