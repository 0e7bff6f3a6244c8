"""The gateway's loop: the game on Zenoh in, the radio's `Gateway` out, reports back on Zenoh.

`run_bridge(transport, inbox, gw, settings)` is the one loop of `chaincatch gateway`. It acts on
the coordinator's messages for a gateway alone (protocol/messages.py): the `GameStart`
(asked on `start` until one comes, and published there before the first cycle: every
robot's cell and role as they are now, so a gateway that arrives or restarts mid-game
starts its robots there; a grid robot that still has its start is resumed instead, and
stays on the cell it stands on, which the next moves go from), each cycle's `CycleGoal`
(`gateway/goal`: the positions after the cycle) and the `GameOverMsg` on `events`. It
holds the liveliness token `gateway/alive`. Each round it handles what arrived (`Follower`
turns it into starts and moves for `gw`), polls the radio once, and publishes:

- `gateway/done`: one `MovesReport` per cycle once every robot has its result (again when
  the coordinator repeats the same goal; when the cycle last followed comes again with other
  cells, as a coordinator resumed from its journal may play it, the robots are moved there
  as that cycle and it is reported anew); the starts are reported as the cycle they were
  given at (0, or the cycle of a game under way);
- `gateway/health`: every robot's link counters, after each report and every second while
  they change.

It also listens to the camera (`camera/poses`, gateway/strays.py): once a cycle is done,
each robot that the camera (or, without it, a grid robot's own word) has off its game cell
gets corrective moves before its next move, and at game over; a robot still off after a few
cycles has its next move reported failed, saying where it is. A cycle's moves wait for a
frame that shows the robots at rest (at most `look_s`); a camera that stops or loses the
robots is one warning, and the robots are followed as without it. After game over the
gateway drains: it finishes once every robot the camera watches has been seen at rest on its
game cell after its last move (corrective moves included), or given up as a stray, or after
`drain_s`; its last line, `strays: ...`, names the robots not seen so, and why.

A message that fails validation is counted and logged (`Rejections`), never fatal; the port
is the `Gateway`'s business (it reopens a port that disappears). The loop ends on a `Stop`
(SIGINT, SIGTERM) or, once the game is over, when the robots are idle and seen on their cells
(or `drain_s` passed).
"""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

from chaincatch.gateway.follow import CycleBook, Follower, Moves, Start
from chaincatch.gateway.gateway import Gateway, GatewayEvent, PortChanged
from chaincatch.gateway.link import START_CYCLE, LinkHealth, MoveDone, MoveFailed, RadioReset
from chaincatch.gateway.strays import (
    CameraView,
    Cell,
    Floor,
    LoopSettings,
    Sighting,
    StrayBook,
    firebird_plan,
    near_edge,
    waypoint,
)
from chaincatch.protocol import keys
from chaincatch.protocol.messages import (
    CycleGoal,
    GameOverMsg,
    GameStart,
    HealthReport,
    MessageRejected,
    ObservedPoses,
    Rejections,
    decode,
    encode,
    kind_of,
)
from chaincatch.protocol.transport import Inbox, Received, Stop, Transport, next_event
from chaincatch.waiting import Waiting, no_coordinator

log = logging.getLogger("chaincatch.gateway")

MAX_EVENTS_PER_ROUND = 256  # bounds one round even when messages keep coming
ASK_TIMEOUT_S = 0.5
SAY_EVERY = 15.0  # seconds between two "waiting for the coordinator" lines
EXIT_OK = 0
Clock = Callable[[], float]


@dataclass(frozen=True)
class BridgeSettings:
    """Which game, and how patient the gateway is with it."""

    game: str
    join_timeout: float = 120.0  # no game start by then: GameError
    ask_every: float = 1.0  # seconds between start queries while there is none
    health_every: float = 1.0  # health is published at least this often while it changes
    drain_s: float = 10.0  # after game over: seconds the robots may take to finish
    loop: LoopSettings = field(default_factory=LoopSettings)  # the camera and the strays


@dataclass
class Bridge:
    """The loop's view: the game followed, the cycles in flight, what was published."""

    transport: Transport
    gw: Gateway
    settings: BridgeSettings
    clock: Clock
    follower: Follower = field(init=False)
    book: CycleBook = field(init=False)
    rejections: Rejections = field(default_factory=lambda: Rejections("gateway"))
    over_at: float | None = None
    health_changed: bool = False
    health_at: float = 0.0
    reports_sent: int = 0
    radio_resets: int = 0
    port_losses: int = 0
    start_step: int = 0  # the cycle the robots were started at (0, or mid-game)
    replay: CycleGoal | None = None  # the cycle under way, come again while its robots moved
    camera: CameraView = field(init=False)
    strays: StrayBook = field(init=False)
    held: CycleGoal | None = None  # a goal waiting for a frame of the robots at rest
    held_at: float = 0.0
    rested_at: dict[str, float] = field(default_factory=dict)  # each robot's last job's end
    failing: dict[tuple[str, int], str] = field(default_factory=dict)  # strays reported
    recheck: bool = False  # game over, strays were sent back: look again when they stop
    settled: set[str] = field(default_factory=set)  # seen on their cell since their last job
    gave_up: set[str] = field(default_factory=set)  # strays not brought back at game over

    def __post_init__(self) -> None:
        robots = frozenset(self.gw.link.robots)
        self.follower = Follower(robots)
        self.book = CycleBook(self.settings.game)
        self.camera = CameraView(robots, self.settings.loop)
        self.strays = StrayBook(self.settings.loop)

    @property
    def game(self) -> str:
        return self.settings.game


# --- what arrives on Zenoh -----------------------------------------------------------------


def on_received(bridge: Bridge, event: Received) -> None:
    """A start, a goal or the game's end; MessageRejected when it is bad."""
    game = bridge.game
    if event.key == keys.camera_poses(game):
        warn(bridge.camera.on_frame(decode(ObservedPoses, event.payload, game), bridge.clock()))
    elif event.key == keys.gateway_goal(game):
        on_goal(bridge, decode(CycleGoal, event.payload, game))
    elif event.key == keys.start(game):
        start = bridge.follower.on_start(decode(GameStart, event.payload, game))
        if start is not None:
            apply(bridge, start)
    elif kind_of(event.payload)[0] == GameOverMsg.KIND:  # on `events`: the rest is not ours
        decode(GameOverMsg, event.payload, game)
        log.info("game %s is over: the gateway finishes what is in flight", game)
        if bridge.over_at is None:  # the coordinator says it again while the gateway drains
            bridge.over_at = bridge.clock()
        if bridge.follower.started and bridge.held is None:  # the last cycle's strays too
            hold(bridge, CycleGoal(game, bridge.follower.step, ()))


def on_goal(bridge: Bridge, goal: CycleGoal) -> None:
    following = bridge.follower.started and not resuming(bridge)
    if following and goal.step == bridge.follower.step:
        if bridge.book.waiting.get(goal.step):
            bridge.replay = goal  # its robots still move: compared once they are done
            return
        if correct(bridge, goal):
            return
    if goal.step <= bridge.follower.step and goal.step in bridge.book.reports:
        publish_report(bridge, goal.step)  # the coordinator asks again: say it again
    if following and goal.step > bridge.follower.step:
        if bridge.held is not None:
            if bridge.held.step == goal.step:
                return  # the coordinator repeats the goal that waits for the camera
            release(bridge)  # a newer goal: the one that waited goes now
        hold(bridge, goal)


# --- strays: robots off the game's cell ----------------------------------------------------


def warn(warnings: list[str]) -> None:
    for warning in warnings:
        log.warning("%s", warning)


def hold(bridge: Bridge, goal: CycleGoal) -> None:
    """Goal `goal` goes out once the camera has seen the robots at rest (or `look_s`)."""
    bridge.held, bridge.held_at = goal, bridge.clock()
    release_when_seen(bridge)


def release_when_seen(bridge: Bridge) -> None:
    """The goal held goes out when no robot waits for a frame any more (a cycle's moves wait
    at most `look_s`; the checks after game over as long as the drain)."""
    if bridge.held is None:
        return
    final = bridge.held.step <= bridge.follower.step  # a check after game over: no moves
    waited = not final and bridge.clock() - bridge.held_at >= bridge.settings.loop.look_s
    if waited or not any(awaits_camera(bridge, n) for n in bridge.follower.cells):
        release(bridge)


def release(bridge: Bridge) -> None:
    """The goal held: its strays brought back first, then its moves (none for the check
    at game over, whose goal is the cycle already followed)."""
    goal, bridge.held = bridge.held, None
    assert goal is not None
    corrections_cycle = max(goal.step, bridge.follower.step + 1)
    sent = [bring_back(bridge, name, corrections_cycle) for name in sorted(bridge.follower.cells)]
    if goal.step > bridge.follower.step:
        apply(bridge, bridge.follower.on_positions(goal.step, goal.positions, goal.roles))
    elif any(sent):
        bridge.recheck = True  # the game is over: look again once they are done


def check_again(bridge: Bridge) -> None:
    """Game over, the robots have stopped: the ones brought back, or not yet seen on their
    cells since their last move (the last cycle's, say, or a check's made too soon) are
    looked at again."""
    if bridge.over_at is None or bridge.held is not None or not bridge.gw.link.idle():
        return
    if bridge.recheck or awaited(bridge):
        bridge.recheck = False
        hold(bridge, CycleGoal(bridge.game, bridge.follower.step, ()))


def unsettled(bridge: Bridge) -> list[str]:
    """The robots not seen at rest on their game cell since their last move, nor given up."""
    done = bridge.settled | bridge.gave_up
    return sorted(name for name in bridge.follower.cells if name not in done)


def awaited(bridge: Bridge) -> list[str]:
    """Game over: the unsettled robots that the camera watches and the radio reaches, which
    the drain waits for."""
    camera, robots = bridge.camera, bridge.gw.link.robots
    if not looking(bridge):
        return []
    return [
        name
        for name in unsettled(bridge)
        if not (camera.lost_sight(name) or robots[name].health.unreachable)
    ]


def looking(bridge: Bridge) -> bool:
    """The camera is waited for: it sends frames and sees robots, or, once the game is
    over, it has stopped sending them (on a loaded machine it may be slow, not gone: the
    drain waits for it, at most `drain_s`)."""
    camera = bridge.camera
    return camera.watching or (bridge.over_at is not None and camera.state == "stopped")


def idle(bridge: Bridge, name: str) -> bool:
    link = bridge.gw.link.robots[name]
    return link.in_flight is None and not link.queue and not link.health.unreachable


def seen_at_rest(bridge: Bridge, name: str) -> Sighting | None:
    """The camera's frame of robot `name` at rest since its last job ended; None when the
    camera is not looked to, or no such frame came yet."""
    if not looking(bridge):
        return None
    return bridge.camera.at_rest(name, bridge.rested_at.get(name, 0.0))


def awaits_camera(bridge: Bridge, name: str) -> bool:
    """Robot `name` is at rest, the camera is looked to for it, but no frame of it at rest
    came."""
    if not (looking(bridge) and idle(bridge, name)) or bridge.camera.lost_sight(name):
        return False
    return seen_at_rest(bridge, name) is None


def stands(bridge: Bridge, name: str) -> tuple[Cell, str, Sighting | None] | None:
    """Where robot `name` stands, who says so and the camera's sighting; None: unknown (it
    still moves, cannot be reached, or is a Fire Bird without a camera)."""
    if not idle(bridge, name):
        return None
    sighting = seen_at_rest(bridge, name)
    if sighting is not None:
        return sighting.pose.cell, "the camera", sighting
    link = bridge.gw.link.robots[name]
    if link.config.driver == "grid":
        return link.confirmed_cell, "its own word", None
    return None


def bring_back(bridge: Bridge, name: str, cycle: int) -> bool:
    """Check robot `name` against its game cell; corrective moves if it is off, and its
    move of `cycle` reported failed once it stayed off too long (after game over: given
    up, no more moves). Whether any were sent; a robot the camera saw at rest on its cell,
    needing nothing, is settled."""
    where = stands(bridge, name)
    if where is None:
        return False
    cell, source, sighting = where
    game = bridge.follower.cells[name]
    verdict = bridge.strays.check(name, cell, game, source, floor_for(bridge, name))
    if verdict.failure is not None:
        if bridge.strays.reported[name] == 1:
            log.warning("robot %s: %s", name, verdict.failure)
        if bridge.over_at is not None:  # no move of its own is left to report it by
            bridge.gave_up.add(name)
            return False
        bridge.failing[(name, cycle)] = verdict.failure
    if verdict.steps:
        log.info("robot %s stands on %s (%s), not %s: brought back", name, cell, source, game)
    link = bridge.gw.link.robots[name]
    if sighting is not None and link.config.driver == "firebird":
        to = game if cell == game else waypoint(cell, game, verdict.steps)
        sent = to is not None and drive_firebird(bridge, name, cycle, sighting, to, cell != game)
    elif verdict.steps:
        bridge.gw.bring_back(name, cycle, cell, verdict.steps)
        bridge.strays.sent(name, moves=len(verdict.steps))
        sent = True
    else:
        sent = False
    if sighting is not None and cell == game and not sent:
        bridge.settled.add(name)
    return sent


def floor_for(bridge: Bridge, name: str) -> Floor | None:
    """Where robot `name`'s corrective moves may drive: the arena, but the cells where the
    gateway's other robots belong and where they were last seen or said they stood."""
    arena = bridge.follower.arena
    if arena is None:
        return None
    blocked: set[Cell] = set()
    for other, cell in bridge.follower.cells.items():
        if other != name:
            blocked.add(cell)
            blocked.update(last_known(bridge, other))
    return Floor(arena.width, arena.height, frozenset(blocked))


def last_known(bridge: Bridge, name: str) -> tuple[Cell, ...]:
    """Where robot `name` was last seen by the camera, and where it last said it stood."""
    sighting = bridge.camera.seen.get(name)
    seen = (sighting.pose.cell,) if sighting is not None else ()
    link = bridge.gw.link.robots[name]
    said = (link.confirmed_cell,) if link.config.driver == "grid" else ()
    return seen + said


def drive_firebird(
    bridge: Bridge, name: str, cycle: int, sighting: Sighting, to: Cell, off: bool
) -> bool:
    """A Fire Bird the camera saw: one timed move to the centre of cell `to` (its game cell,
    or the first of a way round other robots) when it is off its cell or near its edge, or
    a turn when its heading drifted; whether one was sent."""
    calibration = bridge.gw.link.robots[name].config.calibration
    loop = bridge.settings.loop
    plan = firebird_plan(sighting.pose, to, off, calibration, loop.heading_slack_deg, loop.edge)
    if plan is None:
        return False
    bridge.gw.drive_back(name, cycle, plan, to)
    moved = off or near_edge(sighting.pose, to, loop.edge)
    bridge.strays.sent(name, moves=int(moved), turns=int(not moved))
    return True


def correct(bridge: Bridge, goal: CycleGoal) -> bool:
    """The cycle last followed, come again with other cells (a coordinator resumed from its
    journal played it again, otherwise): its report is no longer true, and the robots are
    moved again, as that cycle, to where the game has them now. False: nothing differs."""
    moves = bridge.follower.replayed(goal.step, goal.positions, goal.roles)
    if moves is None:
        return False
    log.warning(
        "cycle %d came again with other cells (the coordinator played it again): "
        "moving the robots there",
        goal.step,
    )
    bridge.book.reports.pop(goal.step, None)
    apply(bridge, [moves])
    return True


def resuming(bridge: Bridge) -> bool:
    """Robots started in a game under way have not all said where they stand: a goal now
    would be moved to from the game's cells, not theirs. It waits: the coordinator repeats
    it (hardware mode), or the next one catches up."""
    return bridge.start_step > 0 and bool(bridge.book.waiting.get(bridge.start_step))


def apply(bridge: Bridge, work: Start | list[Moves]) -> None:
    """Hand starts and moves to the radio, and note which results each cycle waits for."""
    if isinstance(work, Start):
        log.info(
            "sending the start to %d robot(s) at cycle %d", len(work.robots), bridge.follower.step
        )
        bridge.start_step = bridge.follower.step
        bridge.book.expect(bridge.start_step, [s[0] for s in work.robots])
        bridge.gw.start_game(work.robots, resume=bridge.start_step > 0)
        return
    for moves in work:
        bridge.book.expect(moves.cycle, moves.moves)
        bridge.gw.send_moves(moves.cycle, moves.moves, moves.roles)


def ask_start(bridge: Bridge) -> None:
    key = keys.start(bridge.game)
    for raw in bridge.transport.ask(key, b"", ASK_TIMEOUT_S):
        try:
            on_received(bridge, Received(key, raw))
        except MessageRejected as exc:
            bridge.rejections.note(exc, key)


# --- what the radio says -------------------------------------------------------------------


def on_radio(bridge: Bridge, event: GatewayEvent) -> None:
    if isinstance(event, LinkHealth):  # after every job, a corrective move's too
        bridge.rested_at[event.robot] = bridge.clock()
        bridge.settled.discard(event.robot)  # it may have moved: to be seen again
    stray = None
    if isinstance(event, MoveDone | MoveFailed):  # a stray's move failed with its reason
        stray = bridge.failing.pop((event.robot, event.cycle), None)
    if isinstance(event, MoveDone) and stray is not None:
        event = MoveFailed(event.robot, event.cycle, stray)
    if isinstance(event, MoveDone | MoveFailed) and event.cycle == START_CYCLE:
        if isinstance(event, MoveDone) and resuming(bridge):  # no move was made from it yet
            bridge.follower.stands(event.robot, event.cell)
        event = replace(event, cycle=bridge.start_step)  # a start mid-game: that cycle's
    if isinstance(event, MoveDone | MoveFailed):
        if isinstance(event, MoveFailed):
            log.warning(
                "robot %s: move of cycle %d failed: %s", event.robot, event.cycle, event.reason
            )
        report = bridge.book.note(event)
        if report is not None:
            replay = bridge.replay
            if replay is not None and replay.step == report.cycle:  # came again meanwhile
                bridge.replay = None
                if correct(bridge, replay):
                    return
            publish_report(bridge, report.cycle)
    elif isinstance(event, LinkHealth):
        bridge.health_changed = True
    elif isinstance(event, RadioReset):
        log.warning("the base-station radio reset (modem status %d): resending", event.status)
        bridge.radio_resets += 1
        publish_health(bridge)
    elif isinstance(event, PortChanged):
        log.warning(
            "serial port %s%s",
            "back" if event.up else "lost",
            f": {event.error}" if event.error else "",
        )
        bridge.port_losses += 0 if event.up else 1
        publish_health(bridge)


def link_counters(health: LinkHealth) -> dict[str, Any]:
    """One robot's link counters as a health report carries them (the monitor's
    `link_health` of that robot)."""
    return {k: v for k, v in vars(health).items() if k != "robot"}


def publish_report(bridge: Bridge, cycle: int) -> None:
    report = bridge.book.reports[cycle]
    bridge.transport.publish(keys.gateway_done(bridge.game), encode(report))
    bridge.reports_sent += 1
    publish_health(bridge)


def health_report(bridge: Bridge) -> HealthReport:
    robots = {name: link_counters(h) for name, h in bridge.gw.health().items()}
    return HealthReport(
        bridge.game,
        bridge.follower.step,
        bridge.gw.port.is_up,
        robots,
        bridge.rejections.total,
        bridge.radio_resets,
        bridge.port_losses,
    )


def publish_health(bridge: Bridge) -> None:
    bridge.transport.publish(keys.gateway_health(bridge.game), encode(health_report(bridge)))
    bridge.health_changed, bridge.health_at = False, bridge.clock()


# --- the loop ------------------------------------------------------------------------------


def handle_inbox(bridge: Bridge, inbox: Inbox) -> bool:
    """Everything that arrived (bounded); False when a Stop came."""
    for _ in range(MAX_EVENTS_PER_ROUND):
        event = next_event(inbox, 0)
        if event is None:
            return True
        if isinstance(event, Stop):
            log.info("gateway stopped (%s)", event.reason)
            return False
        if isinstance(event, Received):
            try:
                on_received(bridge, event)
            except MessageRejected as exc:
                bridge.rejections.note(exc, event.key)
    return True


def finished(bridge: Bridge) -> bool:
    """The game is over, the robots are idle and every one the camera watches was seen at
    rest on its cell (or given up); or that took longer than `drain_s`."""
    if bridge.over_at is None:
        return False
    if drained(bridge):
        return True
    idle = bridge.held is None and not bridge.recheck and bridge.gw.link.idle()
    return idle and not awaited(bridge)


def drained(bridge: Bridge) -> bool:
    """The drain's `drain_s` passed since game over."""
    over = bridge.over_at
    return over is not None and bridge.clock() - over > bridge.settings.drain_s


def strays_line(bridge: Bridge) -> str:
    """The last line: the strays, and, after game over with a camera, the robots it did not
    see at rest on their cell after their last move, and why."""
    line = bridge.strays.line()
    camera = bridge.camera
    unseen = unsettled(bridge) if bridge.over_at is not None and camera.frames else []
    if not unseen:
        return line
    if drained(bridge):
        stopped = "; the camera had stopped" if camera.state == "stopped" else ""
        why = f"the drain's {bridge.settings.drain_s:g} s passed{stopped}"
    elif not finished(bridge):
        why = "the gateway was stopped"
    elif camera.state == "blind":
        why = "the camera saw none"
    else:
        why = "the camera lost sight of them, or the radio cannot reach them"
    return (
        f"{line}, {len(unseen)} not seen at rest on their cell after their last move "
        f"{unseen} ({why})"
    )


def run_bridge(
    transport: Transport,
    inbox: Inbox,
    gw: Gateway,
    settings: BridgeSettings,
    clock: Clock = time.monotonic,
) -> int:
    """Follow game `settings.game` with the robots behind `gw` until it ends or a Stop."""
    game = settings.game
    bridge = Bridge(transport, gw, settings, clock)
    transport.subscribe(keys.start(game), inbox)
    transport.subscribe(keys.gateway_goal(game), inbox)
    transport.subscribe(keys.events(game), inbox)
    transport.subscribe(keys.camera_poses(game), inbox)
    transport.announce(keys.gateway_alive(game))
    waiting = Waiting(clock(), SAY_EVERY, settings.join_timeout)
    next_ask = waiting.began
    while handle_inbox(bridge, inbox) and not finished(bridge):
        if not bridge.follower.started and clock() >= next_ask:
            if waiting.over(clock()):
                raise no_coordinator(game, settings.join_timeout)
            say_waiting(bridge, waiting.due(clock()))
            ask_start(bridge)
            next_ask = clock() + settings.ask_every
        for event in gw.poll():
            on_radio(bridge, event)
        warn(bridge.camera.tick(clock()))
        release_when_seen(bridge)
        check_again(bridge)
        for report in bridge.book.close_empty():
            publish_report(bridge, report.cycle)
        if bridge.health_changed and clock() - bridge.health_at >= settings.health_every:
            publish_health(bridge)
    publish_health(bridge)
    print(summary(bridge), file=sys.stderr, flush=True)
    print(strays_line(bridge), file=sys.stderr, flush=True)
    return EXIT_OK


def say_waiting(bridge: Bridge, seconds: float | None) -> None:
    """Every SAY_EVERY s without a game start (`seconds` waited, None between), one line for
    the person at the base station (whatever the log level), as the agents say it: the
    gateway is not stuck, it waits."""
    if seconds is None:
        return
    print(
        f"chaincatch gateway: waiting for the coordinator of game {bridge.game}: "
        f"{seconds:.0f} s of {bridge.settings.join_timeout:g}",
        file=sys.stderr,
        flush=True,
    )


def summary(bridge: Bridge) -> str:
    """One line for the end of the run: cycles, reports, moves, rejected messages."""
    health = bridge.gw.health().values()
    done = sum(h.moves_done for h in health)
    failed = sum(h.moves_failed for h in health)
    rejected = dict(bridge.rejections.counts)
    return (
        f"gateway: game {bridge.game}, {bridge.follower.step} cycle(s) followed, "
        f"{bridge.reports_sent} report(s) sent, {done} move(s) done, {failed} failed, "
        f"{bridge.rejections.total} message(s) rejected{f' {rejected}' if rejected else ''}, "
        f"decoder {bridge.gw.decoder_stats}"
    )
