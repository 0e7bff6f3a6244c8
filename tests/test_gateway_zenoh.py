"""The gateway's Zenoh side without a network: its messages, the follower, the report book,
the bridge loop on the in-memory transport against the emulated radio, and the barrier."""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from dataclasses import replace
from typing import Any

import msgpack
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from process_cases import wait_for

from chaincatch.coordinator.engine import start_game
from chaincatch.coordinator.hardware import HardwareSettings, judge
from chaincatch.coordinator.node import (
    Absent,
    Coordinator,
    CoordinatorSettings,
    await_robots,
    coordinator_node,
    send_goal,
)
from chaincatch.coordinator.rules import Cycle
from chaincatch.coordinator.trace import header_line
from chaincatch.errors import GameError
from chaincatch.gateway.bridge import BridgeSettings, run_bridge
from chaincatch.gateway.config import radio_config_from_dict
from chaincatch.gateway.emulator import Emulator, Faults, RadioNetwork, TcpEndpoint
from chaincatch.gateway.follow import CycleBook, Follower, Moves, Start, catch_up
from chaincatch.gateway.gateway import Gateway
from chaincatch.gateway.link import MoveDone, MoveFailed
from chaincatch.protocol import keys
from chaincatch.protocol.keys import gateway_done as done_key
from chaincatch.protocol.keys import gateway_goal as goal_key
from chaincatch.protocol.keys import gateway_health as health_key
from chaincatch.protocol.messages import (
    VERSION,
    CycleGoal,
    EventsMsg,
    GameOverMsg,
    GameStart,
    HealthReport,
    MessageRejected,
    MovesReport,
    decode,
    encode,
)
from chaincatch.protocol.params import make_params
from chaincatch.protocol.transport import Asked, Inbox, MemoryBus, MemoryTransport, Received, Stop

GAME = "g1"

# --- messages ------------------------------------------------------------------------------

MESSAGES = [
    (GameStart(GAME, 0, 9, 8, ("a", "b"), ((1, 2), (3, 4)), ("catcher", "escapee")), GameStart),
    (GameStart(GAME, 12, 9, 8, ("a",), ((8, 7),), ("chain",)), GameStart),
    (CycleGoal(GAME, 3, ((1, 2), (3, 4))), CycleGoal),
    (CycleGoal(GAME, 0, ()), CycleGoal),
    (CycleGoal(GAME, 4, ((1, 2), (3, 4)), ("catcher", "chain")), CycleGoal),
    (MovesReport(GAME, 7, (("a", 1, 2),), (("b", "no-ack"),)), MovesReport),
    (MovesReport(GAME, 0), MovesReport),
    (
        HealthReport(
            GAME, 2, True, {"a": {"sent": 3, "last_status": "ok", "unreachable": False}}, 1, 2, 3
        ),
        HealthReport,
    ),
]


@pytest.mark.parametrize(("msg", "kind"), MESSAGES)
def test_every_message_round_trips(msg: Any, kind: Any) -> None:
    assert decode(kind, encode(msg), GAME) == msg


BAD = [
    (b"\xc1", "malformed"),
    (msgpack.packb({"v": 2, "t": "goal", "game": GAME, "step": 1, "positions": []}), "version"),
    (
        msgpack.packb({"v": 1, "t": "goal", "game": "other", "step": 1, "positions": []}),
        "other-game",
    ),
    (
        msgpack.packb({"v": 1, "t": "goal", "game": GAME, "step": -1, "positions": []}),
        "out-of-range",
    ),
    (
        msgpack.packb({"v": 1, "t": "goal", "game": GAME, "step": 1, "positions": [[1]]}),
        "malformed",
    ),
    (
        msgpack.packb({"v": 1, "t": "goal", "game": GAME, "step": True, "positions": []}),
        "malformed",
    ),
    (msgpack.packb({"v": 1, "t": "goal", "game": GAME, "positions": []}), "malformed"),
    (
        msgpack.packb(
            {"v": 1, "t": "goal", "game": GAME, "step": 1, "positions": [[1, 1]], "roles": ["x"]}
        ),
        "out-of-range",
    ),
    (
        msgpack.packb(
            {"v": 1, "t": "goal", "game": GAME, "step": 1, "positions": [], "roles": ["chain"]}
        ),
        "out-of-range",
    ),
]
START = {"v": 1, "t": "start", "game": GAME, "step": 0, "width": 9, "height": 8}
BAD_STARTS = [
    ({**START, "names": ["a"], "positions": [[9, 0]], "roles": ["catcher"]}, "out-of-range"),
    (
        {**START, "names": ["a", "a"], "positions": [[1, 1]] * 2, "roles": ["chain"] * 2},
        "malformed",
    ),
    ({**START, "names": ["a"], "positions": [[1, 1]], "roles": ["referee"]}, "out-of-range"),
    ({**START, "names": ["a"], "positions": [[1, 1], [2, 2]], "roles": ["chain"]}, "malformed"),
    ({**START, "names": ["a/b"], "positions": [[1, 1]], "roles": ["chain"]}, "malformed"),
    ({**START, "names": ["a"], "positions": [[1, 1]]}, "malformed"),
]


@pytest.mark.parametrize(("data", "reason"), BAD_STARTS)
def test_bad_starts_are_rejected_with_their_reason(data: dict[str, Any], reason: str) -> None:
    with pytest.raises(MessageRejected) as err:
        decode(GameStart, msgpack.packb(data), GAME)
    assert err.value.reason == reason


@pytest.mark.parametrize(("raw", "reason"), BAD)
def test_bad_goals_are_rejected_with_their_reason(raw: bytes, reason: str) -> None:
    with pytest.raises(MessageRejected) as err:
        decode(CycleGoal, raw, GAME)
    assert err.value.reason == reason


@given(st.binary(max_size=200))
def test_no_bytes_make_a_decoder_raise_anything_but_a_rejection(raw: bytes) -> None:
    for kind in (GameStart, CycleGoal, MovesReport, HealthReport):
        with suppress(MessageRejected):
            decode(kind, raw, GAME)


def test_keys_live_in_the_games_namespace() -> None:
    assert goal_key(GAME) == "chaincatch/g1/gateway/goal"
    assert keys.matches(f"{keys.prefix(GAME)}/**", done_key(GAME))
    assert not keys.matches("chaincatch/g2/**", health_key(GAME))


# --- the follower --------------------------------------------------------------------------


def game_start(
    cells: list[tuple[int, int]],
    width: int = 10,
    height: int = 10,
    prefix: str = "r",
    step: int = 0,
) -> GameStart:
    roles = ("catcher",) + ("escapee",) * (len(cells) - 1)
    names = tuple(f"{prefix}{i}" for i in range(len(cells)))
    return GameStart(GAME, step, width, height, names, tuple(cells), roles)


def test_the_start_starts_only_my_robots_once() -> None:
    follower = Follower(frozenset({"r0", "r2", "nobody"}))
    start = follower.on_start(game_start([(1, 1), (2, 2), (3, 3)]))
    assert start == Start((("r0", 0, 1, 1, "catcher"), ("r2", 2, 3, 3, "escapee")))
    assert follower.on_start(game_start([(5, 5), (2, 2), (3, 3)])) is None


def test_a_start_mid_game_starts_the_robots_where_they_are_and_follows_from_that_cycle() -> None:
    follower = Follower(frozenset({"r0", "r1"}))
    start = follower.on_start(game_start([(4, 4), (6, 6)], step=7))
    assert start == Start((("r0", 0, 4, 4, "catcher"), ("r1", 1, 6, 6, "escapee")))
    assert follower.on_positions(7, ((5, 5), (6, 6))) == []  # a cycle it started after
    assert follower.on_positions(8, ((5, 4), (6, 5))) == [Moves(8, {"r0": (1, 0), "r1": (0, -1)})]


def test_positions_become_one_cell_moves_and_repeats_nothing() -> None:
    follower = Follower(frozenset({"r0", "r1"}))
    follower.on_start(game_start([(1, 1), (5, 5)]))
    assert follower.on_positions(1, ((2, 1), (4, 6))) == [Moves(1, {"r0": (1, 0), "r1": (-1, 1)})]
    assert follower.on_positions(1, ((2, 1), (4, 6))) == []  # the same cycle again
    assert follower.on_positions(2, ((2, 1), (4, 6))) == [Moves(2, {"r0": (0, 0), "r1": (0, 0)})]


def test_a_cycle_that_comes_again_otherwise_is_moved_again_from_where_it_sent_them() -> None:
    follower = Follower(frozenset({"r0", "r1"}))
    follower.on_start(game_start([(1, 1), (5, 5)]))
    follower.on_positions(1, ((2, 1), (4, 6)))
    assert follower.replayed(1, ((2, 1), (4, 6))) is None  # the same again: nothing
    assert follower.replayed(0, ((1, 1), (5, 5))) is None  # not the cycle last followed
    again = follower.replayed(1, ((2, 1), (5, 5)), ("catcher", "chain"))  # r1 stayed this time
    assert again == Moves(1, {"r0": (0, 0), "r1": (1, -1)}, {"r0": "catcher", "r1": "chain"})
    assert follower.on_positions(2, ((3, 1), (5, 5))) == [Moves(2, {"r0": (1, 0), "r1": (0, 0)})]
    assert follower.off_cell == 0


def test_the_goals_roles_ride_on_the_last_move_of_my_robots() -> None:
    follower = Follower(frozenset({"r1"}))
    follower.on_start(game_start([(1, 1), (5, 5)]))
    moves = follower.on_positions(2, ((2, 1), (4, 6)), ("catcher", "chain"))
    assert moves == [Moves(1, {"r1": (-1, 1)}), Moves(2, {"r1": (0, 0)}, {"r1": "chain"})]


def test_missed_cycles_are_caught_up_one_cell_per_cycle() -> None:
    follower = Follower(frozenset({"r0"}))
    follower.on_start(game_start([(1, 1)]))
    moves = follower.on_positions(3, ((3, 2),))
    assert moves == [Moves(1, {"r0": (1, 1)}), Moves(2, {"r0": (1, 0)}), Moves(3, {"r0": (0, 0)})]
    assert follower.off_cell == 0
    follower.on_positions(4, ((6, 2),))  # three cells in one cycle: the rules never do that
    assert follower.off_cell == 1


@given(st.lists(st.tuples(st.integers(-1, 1), st.integers(-1, 1)), min_size=1, max_size=8))
def test_catch_up_always_arrives_when_the_rules_were_kept(steps: list[tuple[int, int]]) -> None:
    x, y = 10, 10
    for dx, dy in steps:
        x, y = x + dx, y + dy
    moves = catch_up({"a": (10, 10)}, {"a": (x, y)}, 1, len(steps))
    assert [m.cycle for m in moves] == list(range(1, len(steps) + 1))
    assert (10 + sum(m.moves["a"][0] for m in moves), 10 + sum(m.moves["a"][1] for m in moves)) == (
        x,
        y,
    )


def test_positions_that_do_not_fit_the_game_are_rejected() -> None:
    follower = Follower(frozenset({"r0"}))
    follower.on_start(game_start([(1, 1)]))
    with pytest.raises(MessageRejected):
        follower.on_positions(1, ((1, 1), (2, 2)))  # two positions for one agent
    with pytest.raises(MessageRejected):
        follower.on_positions(1, ((99, 1),))


# --- the report book -------------------------------------------------------------------------


def test_a_cycle_is_reported_once_every_robot_has_its_result() -> None:
    book = CycleBook(GAME)
    book.expect(1, ["a", "b"])
    assert book.note(MoveDone("a", 1, (2, 3))) is None
    assert book.note(MoveDone("a", 1, (2, 3))) is None  # a second result changes nothing
    report = book.note(MoveFailed("b", 1, "no-ack"))
    assert report == MovesReport(GAME, 1, (("a", 2, 3),), (("b", "no-ack"),))
    assert book.reports[1] == report and book.pending == 0
    assert book.note(MoveDone("a", 9, (0, 0))) is None  # a cycle never asked for


def test_judge_names_the_failed_and_the_missing() -> None:
    report = MovesReport(GAME, 1, (("a", 1, 1),), (("b", "no-ack"),))
    assert judge(report, frozenset({"a", "b", "c"})) == ({"b": "no-ack"}, {"c"})
    assert judge(None, frozenset({"a"})) == ({}, {"a"})


# --- the bridge on the in-memory transport, against the emulated radio -----------------------

ROBOTS = radio_config_from_dict(
    {
        "radio": {
            "baud": 115200,
            "status_timeout_s": 0.3,
            "reply_timeout_s": 0.5,
            "backoff_s": 0.02,
            "max_attempts": 2,
        },
        "robots": {
            "robot-0": {"driver": "grid", "address16": 1},
            "robot-1": {"driver": "grid", "address16": 2},
            "robot-2": {"driver": "grid", "address16": 3},
        },
    }
)


@contextmanager
def emulated(faults: Faults | None = None) -> Iterator[str]:
    network = RadioNetwork(ROBOTS, faults or Faults(), baud=115200)
    with Emulator(network, TcpEndpoint(0)) as emulator:
        emulator.start_thread(60)
        yield emulator.url


@contextmanager
def bridge_thread(faults: Faults | None = None) -> Iterator[tuple[MemoryTransport, list[int]]]:
    """The bridge loop in a thread on a memory bus; the coordinator's end and the exit code."""
    bus, inbox, code = MemoryBus(), queue.SimpleQueue(), []  # type: ignore[var-annotated]
    with (
        emulated(faults) as url,
        Gateway.open(url, ROBOTS) as gw,
        bus.transport() as transport,
        bus.transport() as coordinator,
    ):
        thread = threading.Thread(
            target=lambda: code.append(
                run_bridge(transport, inbox, gw, BridgeSettings(GAME, join_timeout=20, drain_s=5))
            )
        )
        thread.start()
        try:
            yield coordinator, code
        finally:
            inbox.put(Stop("test over"))
            thread.join(20)
    assert not thread.is_alive()


def frame(data: dict[str, Any]) -> bytes:
    packed: bytes = msgpack.packb({**data, "game": GAME, "v": VERSION}, use_bin_type=True)
    return packed


def next_report(feed: Inbox, cycle: int, timeout: float = 10.0) -> MovesReport:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            event = feed.get(timeout=max(deadline - time.monotonic(), 0.01))
        except queue.Empty:
            break
        if isinstance(event, Received):
            report = decode(MovesReport, event.payload, GAME)
            if report.cycle == cycle:
                return report
    raise AssertionError(f"no report of cycle {cycle} within {timeout} s")


def test_the_bridge_starts_moves_and_reports_each_cycle() -> None:
    cells = ((2, 2), (5, 5), (8, 8))
    with bridge_thread(Faults(dead=frozenset({"robot-2"}))) as (coordinator, code):
        feed: Inbox = queue.SimpleQueue()
        coordinator.subscribe(done_key(GAME), feed)
        start = game_start(list(cells), 20, 20, prefix="robot-")
        coordinator.publish(keys.start(GAME), b"not msgpack")  # counted, never fatal
        coordinator.publish(keys.start(GAME), encode(start))
        started = next_report(feed, 0)
        assert {n for n, *_ in started.done} == {"robot-0", "robot-1"}
        assert [n for n, _ in started.failed] == ["robot-2"]
        goal = CycleGoal(GAME, 1, ((3, 2), (5, 4), (7, 8)))  # robot-2 moves: it fails
        coordinator.publish(goal_key(GAME), encode(goal))
        report = next_report(feed, 1)
        assert set(report.done) == {("robot-0", 3, 2), ("robot-1", 5, 4)}
        assert [n for n, _ in report.failed] == ["robot-2"]
        coordinator.publish(goal_key(GAME), encode(goal))  # asked again: said again
        assert next_report(feed, 1) == report
        # the monitor feed moves no robot: only the coordinator's goal does
        step = {"type": "step", "step": 2, "positions": [[3, 3], [6, 5], [7, 8]]}
        coordinator.publish(keys.monitor(GAME), frame(step))
        coordinator.publish(goal_key(GAME), encode(CycleGoal(GAME, 2, ((4, 2), (5, 3), (7, 8)))))
        # a stay needs no radio: even the unreachable robot-2 "did" it
        assert set(next_report(feed, 2).done) == {
            ("robot-0", 4, 2),
            ("robot-1", 5, 3),
            ("robot-2", 7, 8),
        }
        coordinator.publish(keys.events(GAME), encode(EventsMsg(GAME, 2)))  # not the end
        coordinator.publish(keys.events(GAME), encode(GameOverMsg(GAME, 2, {}, False)))
        wait_for(lambda: code, "the bridge to leave", 20)  # the robots are idle: it leaves
        assert code == [0]


@pytest.mark.parametrize("moving_s", [0.0, 0.6], ids=["after-its-report", "while-robots-move"])
def test_a_cycle_played_again_otherwise_moves_the_robots_again_and_is_reported_anew(
    moving_s: float,
) -> None:
    """A coordinator resumed from its journal plays its last cycle again, and it goes
    otherwise (an agent missed its move): the gateway drives its robots there, as that
    cycle, and reports that, never the report of the cycle as it went the first time."""
    with bridge_thread(Faults(grid_move_s=moving_s)) as (coordinator, _):
        feed: Inbox = queue.SimpleQueue()
        coordinator.subscribe(done_key(GAME), feed)
        coordinator.publish(
            keys.start(GAME), encode(game_start([(2, 2), (5, 5), (8, 8)], 20, 20, prefix="robot-"))
        )
        next_report(feed, 0)
        first = CycleGoal(GAME, 1, ((3, 2), (5, 4), (8, 8)))
        again = CycleGoal(GAME, 1, ((3, 2), (5, 5), (8, 9)))  # robot-1 missed its move
        coordinator.publish(goal_key(GAME), encode(first))
        if moving_s == 0:
            assert set(next_report(feed, 1).done) == {(f"robot-{i}", *c) for i, c in
                                                     enumerate(first.positions)}  # fmt: skip
        coordinator.publish(goal_key(GAME), encode(again))
        report = next_report(feed, 1)
        assert set(report.done) == {(f"robot-{i}", *c) for i, c in enumerate(again.positions)}
        assert report.failed == ()
        coordinator.publish(goal_key(GAME), encode(again))  # asked again: said again
        assert next_report(feed, 1) == report
        later = CycleGoal(GAME, 2, ((4, 2), (6, 6), (8, 9)))  # and on from there
        coordinator.publish(goal_key(GAME), encode(later))
        assert set(next_report(feed, 2).done) == {
            (f"robot-{i}", *c) for i, c in enumerate(later.positions)
        }


def test_the_bridge_asks_for_the_start_and_publishes_health() -> None:
    state = start_game(make_params(agents=3, width=10, height=10, seed=1))
    with bridge_thread() as (coordinator, _):
        asked: Inbox = queue.SimpleQueue()
        coordinator.serve(keys.start(GAME), asked)
        health: Inbox = queue.SimpleQueue()
        coordinator.subscribe(health_key(GAME), health)
        query = asked.get(timeout=10)
        assert isinstance(query, Asked)
        query.answer(encode(GameStart.of(GAME, state)))
        event = health.get(timeout=10)
        assert isinstance(event, Received)
        report = decode(HealthReport, event.payload, GAME)
        assert set(report.robots) == {"robot-0", "robot-1", "robot-2"} and report.port_up


def test_a_gateway_without_a_coordinator_says_every_15_s_what_it_waits_for(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """No coordinator ever answers: a line every 15 s of the wait (on a clock that a second
    passes per reading), then the error that says how to mend it."""
    ticks = iter(range(10_000))
    bus, inbox = MemoryBus(), queue.SimpleQueue()  # type: ignore[var-annotated]
    with emulated() as url, Gateway.open(url, ROBOTS) as gw, bus.transport() as transport:
        settings = BridgeSettings(GAME, join_timeout=40)
        with pytest.raises(GameError, match="no coordinator of game 'g1' answered within 40 s"):
            run_bridge(transport, inbox, gw, settings, clock=lambda: float(next(ticks)))
    said = [line for line in capsys.readouterr().err.splitlines() if "waiting" in line]
    assert said == [
        f"chaincatch gateway: waiting for the coordinator of game {GAME}: 15 s of 40",
        f"chaincatch gateway: waiting for the coordinator of game {GAME}: 30 s of 40",
    ]


# --- the barrier on the in-memory transport ------------------------------------------------


def cycle_at(step: int) -> Cycle:
    state = start_game(make_params(agents=3, width=10, height=10, seed=1))
    moved = type(state)(
        state.params,
        step,
        np.asarray(state.positions),
        np.asarray(state.roles),
        names=("robot-0", "robot-1", "robot-2"),
    )
    return Cycle(moved)


@contextmanager
def waiting_coordinator(
    transport: MemoryTransport, hardware: HardwareSettings
) -> Iterator[Coordinator]:
    """A coordinator node in hardware mode on `transport`, for the game of `cycle_at`."""
    settings = CoordinatorSettings(GAME, hardware=hardware)
    with coordinator_node(transport, queue.SimpleQueue(), cycle_at(0).state, settings) as node:
        yield node


def test_the_wait_for_a_cycles_report_counts_who_missed_it() -> None:
    bus = MemoryBus()
    expected = frozenset({"robot-0", "robot-1", "robot-2"})
    with (
        bus.transport() as coordinator,
        bus.transport() as gateway,
        waiting_coordinator(coordinator, HardwareSettings(5, robots=expected)) as node,
    ):
        goals: Inbox = queue.SimpleQueue()
        gateway.subscribe(goal_key(GAME), goals)

        def answer() -> None:
            event = goals.get(timeout=5)
            assert isinstance(event, Received)
            goal = decode(CycleGoal, event.payload, GAME)
            gateway.publish(done_key(GAME), encode(MovesReport(GAME, goal.step - 1)))  # stale
            gateway.publish(done_key(GAME), b"junk")
            gateway.publish(
                done_key(GAME),
                encode(
                    MovesReport(GAME, goal.step, (("robot-0", 1, 1),), (("robot-1", "no-ack"),))
                ),
            )

        helper = threading.Thread(target=answer)
        helper.start()
        cycle = cycle_at(4)
        await_robots(node, cycle, send_goal(node, cycle))
        helper.join(5)
    stats = node.robots
    assert (stats.cycles, stats.reported, stats.no_report) == (1, 1, 0)
    assert stats.failed == {"robot-1": 1} and stats.missing == {"robot-2": 1}
    assert node.rejections.counts == {"malformed": 1}


def test_a_silent_gateway_is_waited_for_in_time_and_the_game_goes_on() -> None:
    bus = MemoryBus()
    hardware = HardwareSettings(0.3, 0.1, frozenset({"robot-0"}))
    with bus.transport() as coordinator, waiting_coordinator(coordinator, hardware) as node:
        node.gateway_up = True  # there, but its report never comes
        started = time.monotonic()
        cycle = cycle_at(1)
        await_robots(node, cycle, send_goal(node, cycle))
        assert time.monotonic() - started < 2.0
    assert node.robots.no_report == 1 and node.robots.missing == {"robot-0": 1}


def test_a_gone_gateway_holds_the_game_until_it_is_back_or_the_absent_limit() -> None:
    bus = MemoryBus()
    hardware = HardwareSettings(0.2, 0.05, frozenset({"robot-0"}))
    with bus.transport() as first, bus.transport() as second, bus.transport() as gateway:
        with waiting_coordinator(first, hardware) as node:  # no gateway token at all
            node.settings = replace(node.settings, absent_limit=0.5)
            cycle = cycle_at(1)
            with pytest.raises(Absent, match=r"gateway of game \S+ has been gone for 0\.5 s"):
                await_robots(node, cycle, send_goal(node, cycle))
        with waiting_coordinator(second, hardware) as node:
            goals: Inbox = queue.SimpleQueue()
            gateway.subscribe(goal_key(GAME), goals)

            def come_back() -> None:  # after the report's timeout: it was waited for
                time.sleep(0.6)
                gateway.announce(keys.gateway_alive(GAME))
                while not isinstance(event := goals.get(timeout=5), Received):
                    continue
                goal = decode(CycleGoal, event.payload, GAME)
                report = MovesReport(GAME, goal.step, (("robot-0", 1, 1),))
                gateway.publish(done_key(GAME), encode(report))

            helper = threading.Thread(target=come_back)
            helper.start()
            cycle = cycle_at(2)
            await_robots(node, cycle, send_goal(node, cycle))
            helper.join(5)
    assert (node.robots.reported, node.robots.no_report) == (1, 0)


def test_the_health_map_is_what_the_monitor_reads_as_link_health() -> None:
    from chaincatch.coordinator.trace import step_line
    from chaincatch.monitor.frames import check_step

    report = MESSAGES[-1][0]
    assert isinstance(report, HealthReport)
    health = decode(HealthReport, encode(report), GAME)
    cycle = cycle_at(1)
    head = header_line(cycle.state)
    check_step({**step_line(cycle), "link_health": health.robots}, head)
