"""The coordinator's loop over a `Transport`: seats, presence, cycles, events, the monitor feed.

`run_coordinator(transport, start, settings)` plays the game that `start_game` set up with the
moves of the agent processes: it answers join queries (robot name -> id, cell, role,
params and a fresh secret token; the same name always gets the same id), waits until every
robot is seated and alive (liveliness tokens; a robot that turns its seat down is logged
at once, with its reason, and named so in the error if the wait then times out), then for
each cycle publishes the state, collects the moves until every present robot has moved or
the deadline passed (a missing move is "stay" and is recorded in the cycle's `missed`),
applies the very `apply_cycle` that `simulate` uses, and publishes the cycle's events, a
monitor frame and the next state.

Everything arrives through one inbox read by one loop (`wait_until`); `handle` is the one
place where an event changes the coordinator's view. A bad message is rejected, counted
and logged (`Rejections`), never fatal. The clock is injected, so tests can drive it.

For an XBee gateway, the coordinator publishes a `GameStart` before the first cycle (and
answers it on `start` with the game as it is then), and after each cycle's moves are
applied, before the next state, the cycle's `CycleGoal`. In hardware mode
(`settings.hardware`) it first waits for the gateway's liveliness token, and each cycle for
the gateway's `MovesReport` of that cycle, repeating the goal (coordinator/hardware.py). A
report that does not come in time is counted and the game goes on; but while the gateway
itself is gone (its token), the game waits for it to come back, up to the absent limit.
These waits are conditions of the same loop: joins, presence changes and Ctrl-C are
handled while it waits.

A journal (`settings.journal`, coordinator/journal.py) gets every finished cycle, and the
robots' tokens when they change, on disk before the next state is published; a game
resumed from it (`run_coordinator(..., resumed=...)`) starts from its last cycle with the
same tokens, waits up to one deadline for the robots to come back, and plays on.
A cycle in which no robot is present waits its whole deadline (a router restarting must
not let the game run to its cap in a second); when no robot has answered for
`settings.absent_limit` seconds the game stops, with that reason (`Outcome.reason`).

The pace (`settings.rate`, cycles per second; 0: as fast as the moves come): a cycle's
state goes out at least 1/rate seconds after the previous one, the loop handling events
while it waits. Only the time changes, never the game: the same moves, the same trace.
The header frame carries the rate (and whether robots set the pace) for the monitor.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from typing import Any

import msgpack

from chaincatch.coordinator.engine import Record, result_object
from chaincatch.coordinator.hardware import BarrierStats, HardwareSettings, wait_for_gateway
from chaincatch.coordinator.hardware import await_robots as await_robots  # importable from here too
from chaincatch.coordinator.hardware import send_goal as send_goal
from chaincatch.coordinator.journal import JournalFile
from chaincatch.coordinator.roster import Absent as Absent  # raised here, caught by callers
from chaincatch.coordinator.roster import MoveBox, Roster
from chaincatch.coordinator.rules import Cycle, apply_cycle
from chaincatch.coordinator.trace import header_line, observed_entry, step_line
from chaincatch.errors import GameError
from chaincatch.protocol import keys
from chaincatch.protocol.feed_history import FeedHistory
from chaincatch.protocol.messages import (
    GAME_OVER,
    VERSION,
    Bounds,
    EventsMsg,
    GameOverMsg,
    GameStart,
    HealthReport,
    JoinRefused,
    JoinReply,
    JoinRequest,
    MessageRejected,
    MoveMsg,
    MovesReport,
    ObservedPoses,
    Rejections,
    SeatDeclined,
    StateMsg,
    decode,
    encode,
)
from chaincatch.protocol.state import ROLE_NAMES, GameState
from chaincatch.protocol.transport import Asked, Event, Inbox, Presence, Received, Stop, Transport
from chaincatch.protocol.transport import next_event as _next
from chaincatch.stopping import Stopped

log = logging.getLogger("chaincatch.coordinator")

FrameSink = Callable[[dict[str, Any]], None]
SAY_EVERY = 15.0  # seconds between two "waiting for robots" lines
Clock = Callable[[], float]


@dataclass(frozen=True)
class CoordinatorSettings:
    """How long the coordinator waits, and for what (every value can be set on the CLI)."""

    game: str
    join_timeout: float = 60.0  # seconds to wait for every robot before the first cycle
    deadline: float = 10.0  # seconds a cycle waits for moves; generous: no move is late
    resend: float = 0.5  # the state is published again this often while moves are missing
    linger: float = 3.0  # after game over: seconds to wait for the agents to leave
    hardware: HardwareSettings | None = None  # robots: wait for "move done" (module doc)
    on_frame: FrameSink | None = None  # every monitor frame too (an MCAP recording)
    rate: float = 0.0  # at most this many cycles a second (0: as fast as possible)
    journal: JournalFile | None = None  # every finished cycle, fsynced (the module doc)
    absent_limit: float = 30.0  # no robot answered this long: the game stops
    # the camera's newest frame, at the end of each cycle that brought one (the trace's)
    on_observed: Callable[[dict[str, Any]], None] | None = None


@dataclass
class Coordinator:
    """The coordinator's view of the game; changed only by `handle` and the cycle loop."""

    transport: Transport
    inbox: Inbox
    settings: CoordinatorSettings
    state: GameState
    clock: Clock = time.monotonic
    roster: Roster = field(init=False)
    box: MoveBox = field(init=False)
    rejections: Rejections = field(default_factory=lambda: Rejections("coordinator"))
    header: dict[str, Any] = field(init=False)
    over: bool = False
    state_bytes: bytes = b""  # the open cycle's state message
    decisions: dict[int, int] = field(default_factory=dict)  # last cycle's decide_us by id
    gateway_up: bool = False  # hardware mode: the gateway's token is alive
    awaiting: int | None = None  # hardware mode: the cycle whose report the loop waits for
    report: MovesReport | None = None  # ... and that report, once it came
    link_health: dict[str, dict[str, Any]] = field(default_factory=dict)  # the gateway's last
    observed: dict[str, Any] | None = None  # hardware mode: the camera's last frame
    robots: BarrierStats = field(default_factory=BarrierStats)
    opened_at: float = 0.0  # when the open cycle's state first went out (the pace)
    answered_at: float = 0.0  # when a cycle last had a robot's move
    stop: Stopped | None = None  # a stop that came after a cycle was played, before the next
    declined: dict[str, str] = field(default_factory=dict)  # robot name -> why it said no
    history: FeedHistory = field(default_factory=FeedHistory)  # for a monitor that joins late

    def __post_init__(self) -> None:
        self.roster = Roster(self.state.names)
        self.box = MoveBox(self.state.step + 1)
        self.bounds = Bounds.of(self.state.params)
        self.header = {
            **header_line(self.state),
            "game": self.settings.game,
            "v": VERSION,
            "rate": self.settings.rate,
            "hardware": self.settings.hardware is not None,
            "started": time.time(),  # the monitor's elapsed time; tells game from next game
        }
        self.done_key = keys.gateway_done(self.settings.game)
        self.health_key = keys.gateway_health(self.settings.game)
        self.camera_key = keys.camera_poses(self.settings.game)
        self.gateway_key = keys.gateway_alive(self.settings.game)
        self.start_key = keys.start(self.settings.game)
        # every key its `declined/*` subscription brings starts so (a prefix test: moves,
        # the hot path, pass here each time)
        self.declined_prefix = keys.all_declined(self.settings.game).removesuffix("*")

    @property
    def game(self) -> str:
        return self.settings.game


# --- the one place where events change the coordinator's view ---------------------------


def handle(node: Coordinator, event: Event) -> None:
    if isinstance(event, Stop):
        raise Stopped(event.reason)
    try:
        if isinstance(event, Received):
            if event.key == node.done_key:
                on_report(node, event)
            elif event.key == node.health_key:
                on_health(node, event)
            elif event.key == node.camera_key:
                node.observed = observed_entry(decode(ObservedPoses, event.payload, node.game))
            elif event.key.startswith(node.declined_prefix):
                on_declined(node, event)
            else:
                on_move(node, event)
        elif isinstance(event, Asked):
            on_query(node, event)
        elif isinstance(event, Presence):
            if event.key == node.gateway_key:
                on_gateway(node, event)
            else:
                on_presence(node, event)
    except MessageRejected as exc:
        node.rejections.note(exc, event.key)


def on_move(node: Coordinator, event: Received) -> None:
    move = decode(MoveMsg, event.payload, node.game, node.bounds)
    if keys.last_chunk(event.key) != node.roster.names[move.id]:
        raise MessageRejected("foreign", f"move for robot {move.id} published on {event.key}")
    node.box.offer(move, node.roster.tokens)


def on_declined(node: Coordinator, event: Received) -> None:
    """A robot turned its seat down (it cannot play the game's strategies): said at once,
    and in the error if the game then cannot start for want of it."""
    declined = decode(SeatDeclined, event.payload, node.game)
    if keys.last_chunk(event.key) != declined.name:
        raise MessageRejected("foreign", f"{declined.name!r} declined on {event.key}")
    robot = node.roster.ids.get(declined.name)
    if robot is None or robot in node.roster.present():
        return  # not of this game, or seated and playing since
    log.warning("robot %s declined its seat: %s", declined.name, declined.reason)
    node.declined[declined.name] = declined.reason


def on_query(node: Coordinator, event: Asked) -> None:
    if event.key == node.start_key:  # a gateway that arrives: the robots as they are now
        event.answer(encode(GameStart.of(node.game, node.state)))
        return
    if keys.matches(event.key, keys.monitor_header(node.game)):  # `*` for every game too
        event.answer(msgpack.packb(node.header, use_bin_type=True))
        return
    if keys.matches(event.key, keys.monitor_history(node.game)):
        event.answer(node.history.encode(node.game))
        return
    try:
        request = decode(JoinRequest, event.payload, node.game)
    except MessageRejected:
        event.answer(None)
        raise
    if keys.last_chunk(event.key) != request.name:
        event.answer(None)  # the router binds join/<name> to name's credential: keep it so
        raise MessageRejected("foreign", f"join as {request.name!r} asked on {event.key}")
    event.answer(encode(seat_reply(node, request.name)))


def seat_reply(node: Coordinator, name: str) -> JoinReply | JoinRefused:
    if name not in node.roster.ids:
        known = ", ".join(node.roster.names[:10])
        return JoinRefused(
            node.game, name, f"no robot {name!r} in this game (robots: {known}, ...)"
        )
    if node.over:
        return JoinRefused(node.game, name, GAME_OVER)
    robot, token = node.roster.seat(name)
    x, y = (int(v) for v in node.state.positions[robot])
    log.info("robot %s seated as id %d", name, robot)
    role = ROLE_NAMES[int(node.state.roles[robot])]
    return JoinReply(
        node.game,
        name,
        robot,
        token,
        node.state.step + 1,
        x,
        y,
        role,
        node.state.params,
        node.state.names,
    )


def on_presence(node: Coordinator, event: Presence) -> None:
    name = keys.last_chunk(event.key)
    if name not in node.roster.ids:
        return
    was = node.roster.ids[name] in node.roster.present()
    node.roster.set_alive(name, event.alive)
    now = node.roster.ids[name] in node.roster.present()
    if was and not now and not node.over:
        log.warning(
            "robot %s (id %d) is missing since cycle %d: its moves count as missed",
            name,
            node.roster.ids[name],
            node.box.cycle,
        )
    elif now and not was and node.state.step > 0:
        log.warning(
            "robot %s (id %d) is back at cycle %d", name, node.roster.ids[name], node.box.cycle
        )


def on_report(node: Coordinator, event: Received) -> None:
    """The gateway's moves-done report: kept if it is the one the loop waits for."""
    report = decode(MovesReport, event.payload, node.game)
    if report.cycle != node.awaiting:
        if report.failed:
            log.warning("gateway: cycle %d (late): failed %s", report.cycle, dict(report.failed))
        return
    node.report = report


def on_health(node: Coordinator, event: Received) -> None:
    """The gateway's link-health report: each robot's counters, for the monitor frames."""
    node.link_health = dict(decode(HealthReport, event.payload, node.game).robots)


def on_gateway(node: Coordinator, event: Presence) -> None:
    if node.gateway_up and not event.alive and node.over:
        log.info("the gateway left after game over")  # as it should: nothing stands still
    elif node.gateway_up and not event.alive:
        log.warning("the gateway left at cycle %d: its robots stand still", node.box.cycle)
    elif event.alive and not node.gateway_up:
        log.info("the gateway is here")
    node.gateway_up = event.alive


# --- waiting --------------------------------------------------------------------------------


def wait_until(
    node: Coordinator,
    done: Callable[[], bool],
    seconds: float,
    tick: Callable[[], None] | None = None,
    every: float = 1.0,
) -> bool:
    """Handle events until `done()` or `seconds` passed; `tick()` runs every `every` s."""
    deadline = node.clock() + seconds
    next_tick = node.clock() + every if tick is not None else deadline
    while not done():
        now = node.clock()
        if now >= deadline:
            return False
        if tick is not None and now >= next_tick:
            tick()
            next_tick = now + every
        event = _next(node.inbox, min(deadline, next_tick) - now)
        if event is not None:
            handle(node, event)
    return True


def wait_for_robots(node: Coordinator) -> None:
    """Block until every robot is seated and alive, or GameError naming who is missing."""
    timeout = node.settings.join_timeout
    began = node.clock()

    def say_who() -> None:  # the person at the base station sees what the game waits for
        missing = node.roster.missing()
        log.warning("waiting for %d robot(s) (%s): %.0f of %g s", len(missing),
                    ", ".join(missing[:10]), node.clock() - began, timeout)  # fmt: skip

    if not wait_until(node, lambda: not node.roster.missing(), timeout, say_who, SAY_EVERY):
        missing = node.roster.missing()
        shown = ", ".join(
            f"{name} (declined: {node.declined[name]})" if name in node.declined else name
            for name in missing[:20]
        ) + (f" and {len(missing) - 20} more" if len(missing) > 20 else "")
        fix = (
            "; a robot that declined needs the strategy where its agent runs"
            if any(name in node.declined for name in missing)
            else ""
        )
        raise GameError(
            f"{len(missing)} robot(s) did not join within {timeout:g} s: {shown}; start their "
            f"agents (chaincatch agent --robot NAME) or raise --join-timeout{fix}"
        )


# --- one cycle ------------------------------------------------------------------------------


def open_cycle(node: Coordinator) -> None:
    """Publish the state and start collecting the moves of the next cycle."""
    node.box = MoveBox(node.state.step + 1)
    node.state_bytes = encode(StateMsg.of(node.game, node.state))
    node.opened_at = node.clock()
    send_state(node)


def keep_pace(node: Coordinator) -> None:
    """With a rate: handle events until 1/rate has passed since the open cycle began.

    The cycle is played already: a stop meanwhile is kept in `node.stop`, for the game's
    loop to honour once that cycle is recorded (its trace line, its catches in the result).
    """
    if node.settings.rate <= 0:
        return
    left = node.opened_at + 1.0 / node.settings.rate - node.clock()
    if left > 0:
        try:
            wait_until(node, lambda: False, left)
        except Stopped as stop:
            node.stop = stop


def send_state(node: Coordinator) -> None:
    node.transport.publish(keys.state(node.game), node.state_bytes)


def play_cycle(node: Coordinator) -> Cycle:
    """Collect the open cycle's moves, apply them, open the next cycle, send the events.

    The next state goes out before the events and the bookkeeping, so that the agents
    decide while the coordinator writes.
    """
    state, present = node.state, node.roster.present
    wait_until(
        node,
        lambda: bool(present()) and node.box.complete(present()),
        node.settings.deadline,
        tick=lambda: send_state(node),
        every=node.settings.resend,
    )
    targets, missed = node.box.targets(state)
    cycle = apply_cycle(state, targets, missed=missed)
    goal_again = send_goal(node, cycle)  # for a gateway: it moves its robots there
    if node.settings.hardware is not None:
        await_robots(node, cycle, goal_again)
    node.state, node.decisions = cycle.state, node.box.decide_us
    if node.box.cells:
        node.answered_at = node.clock()
    if node.settings.journal is not None:  # on disk before the next state goes out
        node.settings.journal.seats(node.roster.tokens)
        node.settings.journal.cycle(cycle)
    keep_pace(node)
    if not node.state.over and node.stop is None:
        open_cycle(node)
    node.transport.publish(keys.events(node.game), encode(events_of(node.game, cycle)))
    return cycle


def events_of(game: str, cycle: Cycle) -> EventsMsg:
    return EventsMsg(
        game,
        cycle.state.step,
        tuple((c.by, c.caught) for c in cycle.catches),
        tuple((r.by, r.caught, r.reason) for r in cycle.rejected),
        tuple(cycle.missed),
    )


def monitor_step(node: Coordinator, cycle: Cycle) -> dict[str, Any]:
    """The trace's step line, with the game, presence, each robot's decision time and, in
    hardware mode, the gateway's last link-health counters (so recordings have them too)."""
    names = node.state.names
    frame = {
        **step_line(cycle),
        "game": node.game,
        "v": VERSION,
        "presence": node.roster.presence(),
        "decision_ms": {names[i]: us / 1000.0 for i, us in sorted(node.decisions.items())},
    }
    if node.link_health:
        frame["link_health"] = node.link_health
    if node.observed is not None:
        frame["observed"] = node.observed
    return frame


def publish_frame(node: Coordinator, frame: dict[str, Any]) -> None:
    node.transport.publish(keys.monitor(node.game), msgpack.packb(frame, use_bin_type=True))
    node.history.add(frame)
    if node.settings.on_frame is not None:
        node.settings.on_frame(frame)


# --- the game -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Outcome:
    """The game's result object, whether it was stopped early, and what was rejected.

    One fact under two names: `aborted` here and in the game-over message (a protocol
    field, kept), `"stopped": true` in the result object (a user's key, docs/rules.md §4).
    A game is aborted exactly when its result says stopped.
    """

    result: dict[str, Any]
    aborted: bool  # the result's "stopped"
    rejected: dict[str, int]
    played: int  # cycles played
    robots: BarrierStats | None = None  # hardware mode: what the robots' reports said
    reason: str = ""  # why the game stopped early, when it was not a Stop (e.g. absent)


@dataclass(frozen=True)
class Resumed:
    """A game taken up from its journal: the state after its last cycle, its record so far,
    the robots' tokens, and the cycles it played (the monitor's history of them)."""

    state: GameState
    record: Record
    tokens: dict[int, str]
    cycles: tuple[Cycle, ...] = ()


@contextmanager
def coordinator_node(
    transport: Transport,
    inbox: Inbox,
    start: GameState,
    settings: CoordinatorSettings,
    clock: Clock = time.monotonic,
) -> Iterator[Coordinator]:
    """The coordinator's subscriptions, queryables and token, on `transport`, for one game."""
    node = Coordinator(transport, inbox, settings, start, clock)
    game = settings.game
    transport.subscribe(keys.moves(game), inbox)
    transport.subscribe(keys.all_declined(game), inbox)
    transport.serve(keys.joins(game), inbox)
    transport.serve(keys.monitor_header(game), inbox)
    transport.serve(keys.monitor_history(game), inbox)
    transport.serve(keys.start(game), inbox)
    transport.watch(keys.all_alive(game), inbox)
    if settings.hardware is not None:
        transport.subscribe(keys.gateway_done(game), inbox)
        transport.subscribe(keys.gateway_health(game), inbox)
        transport.subscribe(keys.camera_poses(game), inbox)
        transport.watch(keys.gateway_alive(game), inbox)
    transport.announce(keys.coordinator(game))
    yield node


def run_coordinator(
    transport: Transport,
    inbox: Inbox,
    start: GameState,
    settings: CoordinatorSettings,
    on_cycle: Callable[[Cycle], None] | None = None,
    clock: Clock = time.monotonic,
    resumed: Resumed | None = None,
) -> Outcome:
    """Seat every robot, play every cycle, announce the end; the game's outcome."""
    warm_up(resumed.state if resumed is not None else start)  # before robots can see us
    with coordinator_node(transport, inbox, start, settings, clock) as node:
        publish_frame(node, node.header)
        record = take_up(node, resumed) if resumed is not None else Record()
        aborted, reason = False, ""
        try:
            seat_robots(node, resumed is not None)
            announce_start(node)
            play_cycles(node, record, on_cycle)
        except Stopped as stop:
            log.warning("coordinator stopped (%s) at cycle %d", stop, node.state.step)
            aborted = True
        except Absent as absent:
            log.error("%s", absent)
            aborted, reason = True, str(absent)
        return end_game(node, record, aborted, reason)


def seat_robots(node: Coordinator, resuming: bool) -> None:
    """Wait for the gateway (hardware mode) and every robot; a resumed game waits for the
    robots its journal seated. The seats go to the journal."""
    if node.settings.hardware is not None:
        wait_for_gateway(node)
    if not resuming:
        wait_for_robots(node)
    else:
        wait_until(node, lambda: not node.roster.missing(), node.settings.deadline)
    if node.settings.journal is not None:
        node.settings.journal.seats(node.roster.tokens)


def announce_start(node: Coordinator) -> None:
    """Announce the start and open the first cycle (none for a game already over)."""
    node.transport.publish(node.start_key, encode(GameStart.of(node.game, node.state)))
    node.answered_at = node.clock()
    if not node.state.over:
        open_cycle(node)


def play_cycles(
    node: Coordinator, record: Record, on_cycle: Callable[[Cycle], None] | None
) -> None:
    """Play cycles until the game is over; raises Stopped or Absent to end it early."""
    told: dict[str, Any] | None = None  # the camera's frame the last cycle recorded
    while not node.state.over:
        cycle = play_cycle(node)
        record.add(cycle)
        publish_frame(node, monitor_step(node, cycle))
        told = tell_observed(node, told)
        if on_cycle is not None:
            on_cycle(cycle)
        if node.stop is not None:
            raise node.stop
        check_absent(node)


def tell_observed(node: Coordinator, told: dict[str, Any] | None) -> dict[str, Any] | None:
    """Hand the camera's frame to `on_observed` once: a camera that stopped is not frozen.
    The frame now told."""
    frame = node.observed
    if frame not in (None, told) and node.settings.on_observed is not None:
        node.settings.on_observed(frame)
        return frame
    return told


def end_game(node: Coordinator, record: Record, aborted: bool, reason: str) -> Outcome:
    """Announce the end with the game's result; the outcome."""
    result = result_object(node.state, record)
    if aborted:  # the result says "stopped" and how far it went (our keys: docs/rules.md §4)
        result = {**result, "stopped": True, "cycles": node.state.step}
    finish(node, result, aborted)
    robots = node.robots if node.settings.hardware is not None else None
    counts = dict(node.rejections.counts)
    return Outcome(result, aborted, counts, node.state.step, robots, reason)


def warm_up(state: GameState) -> None:
    """Apply a cycle in which nobody moves to `state`, and drop it: the rules' compiled
    kernel (the `fast` extra) is loaded now, while the agents start, not in the first cycle
    (measured: 0.37 s, a first cycle 1000 times as long as the next). Done before the
    coordinator's token and queryables exist, so that no join or reseat waits for it.
    A game too small for the kernels to pay off plays on numpy (chaincatch/compiled.py), as
    `simulate` plays it: nothing to load then."""
    apply_cycle(state, state.positions.copy())


def take_up(node: Coordinator, resumed: Resumed) -> Record:
    """The journal's game: its last state, the robots' tokens; its record so far."""
    node.state = resumed.state
    node.box = MoveBox(resumed.state.step + 1)
    node.roster.restore(resumed.tokens)
    for cycle in resumed.cycles:  # a monitor that joins now sees the game from its start
        node.history.add({**step_line(cycle), "game": node.game})
    log.warning("game %s resumed at cycle %d from its journal", node.game, node.state.step)
    return resumed.record


def check_absent(node: Coordinator) -> None:
    limit = node.settings.absent_limit
    if node.clock() - node.answered_at >= limit:
        raise Absent(
            f"no robot answered for {limit:g} s (--absent-limit): game {node.game} stopped "
            f"at cycle {node.state.step}; check the router and the agents, then restart "
            "the coordinator with its --journal to go on"
        )


def finish(node: Coordinator, result: dict[str, Any], aborted: bool) -> None:
    """Announce game over, feed the monitor the result, give the agents time to leave."""
    node.over = True
    over = encode(GameOverMsg(node.game, node.state.step, result, aborted))

    def send_over() -> None:  # on the agents' feed and on the observers' events
        node.transport.publish(keys.state(node.game), over)
        node.transport.publish(keys.events(node.game), over)

    send_over()
    publish_frame(node, {"type": "result", **result, "game": node.game, "v": VERSION})
    with suppress(Stopped):  # a second stop while the agents leave: leave now
        wait_until(
            node,
            # a gateway still brings its robots onto their last cells: the network stays
            lambda: not node.roster.present() and not node.gateway_up,
            node.settings.linger,
            tick=send_over,
            every=node.settings.resend,
        )
