"""One robot's agent process over a `Transport`: join, then decide and move every cycle.

The agent subscribes to the game's state feed (states, then game over), asks the
coordinator for its seat (by robot name: id, token, params), holds a liveliness token while it plays, and for
each new state calls the very `decide(state, [my_id])` that `simulate` calls for every
agent, and publishes its move with the CPU time the decision took. The strategy follows the
role in the state (an escapee that is caught decides as a chain member from then on);
`escapee`/`chain` override the game's strategies for this robot only. An agent that cannot
load the strategies it would play turns its seat down (`SeatDeclined` on `declined/<name>`,
with the reason) and stops with the StrategyError, so the coordinator can say why.

`run_agent` is the loop: it ends with 0 on game over or a Stop event (SIGINT, SIGTERM),
with 1 when the coordinator stayed away for longer than `coordinator_grace`. A coordinator
whose token disappears is waited for, not given up on: it may have been restarted (it
resumes from its journal), the router may be restarting, or this very process may have
been stopped for longer than its lease (its session closed and came back, and with it
every token it sees). When the coordinator's token is back, the agent asks for its seat
again (same id; the coordinator may give a fresh token) and plays on from the next state.
Bad messages are counted and logged, never fatal.

With `stay` (`chaincatch agent --stay`, as `launch` runs every agent) the process outlives
the game: at game over it says the result and that it waits, then asks for a seat until
the next game of the same id has a coordinator (the last one, saying goodbye, refuses with
"the game is over": that is waited out too), and plays it; until Ctrl-C (a coordinator gone for longer than the grace, or one that
refuses the seat it came back to, is a game that ended too: the next one is waited for).
Discovery is the
join queryable itself: a game id is one seat per robot at a time, game after game. The
person at the host reads one line per game and robot (seated; game over with the result),
and a line every SAY_EVERY s while it waits, whatever the log level.
"""

from __future__ import annotations

import logging
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from chaincatch.agent import plugins
from chaincatch.agent.lines import agent_line, next_game_text, over_text, seated_text, waiting_text
from chaincatch.agent.strategies import decide
from chaincatch.errors import ConfigError, GameError, StrategyError, TooLate
from chaincatch.protocol import keys
from chaincatch.protocol.messages import (
    GAME_OVER,
    MAX_REASON,
    Bounds,
    GameOverMsg,
    JoinRefused,
    JoinReply,
    JoinRequest,
    MessageRejected,
    MoveMsg,
    Rejections,
    SeatDeclined,
    StateMsg,
    build_message,
    check_envelope,
    encode,
    kind_of,
)
from chaincatch.protocol.params import Params
from chaincatch.protocol.transport import Inbox, Presence, Received, Stop, Transport, next_event
from chaincatch.stopping import Stopped
from chaincatch.waiting import Waiting, no_coordinator

log = logging.getLogger("chaincatch.agent")

EXIT_OVER, EXIT_LOST = 0, 1
SAY_EVERY = 15.0  # seconds between two "waiting for the coordinator" lines


@dataclass(frozen=True)
class AgentSettings:
    """Which robot this process plays, and how long it waits to be seated."""

    game: str
    name: str
    escapee: str | None = None  # this robot's own escapee strategy (default: the game's)
    chain: str | None = None  # this robot's own chain strategy (default: the game's)
    join_timeout: float = 60.0
    coordinator_grace: float = 60.0  # seconds to wait for a coordinator that left
    ask_timeout: float = 2.0
    retry: float = 0.3  # seconds between join attempts while no coordinator answers
    stay: bool = False  # after game over, wait for the next game of the same id and play it

    def __post_init__(self) -> None:
        if not self.coordinator_grace > 0:
            raise ConfigError(
                f"--coordinator-grace {self.coordinator_grace:g}: give the seconds to wait "
                "for a coordinator that left, more than 0"
            )


@dataclass(frozen=True)
class Seat:
    """What the coordinator told this robot when it joined."""

    id: int
    token: str
    params: Params
    names: tuple[str, ...]

    move_key: str = ""  # where this robot's moves go

    @property
    def bounds(self) -> Bounds:
        return Bounds.of(self.params)


@dataclass
class LastMove:
    """The last cycle this agent moved in, and the move it sent (sent again if asked again)."""

    cycle: int = 0
    payload: bytes = b""
    rejections: Rejections = field(default_factory=lambda: Rejections("agent"))


@dataclass
class CoordinatorWatch:
    """Whether the coordinator is here, since when it is gone, and if the seat is to be asked."""

    grace: float
    gone_since: float | None = None
    reseat: bool = False  # it came back: ask for the seat again before answering

    def left(self, now: float) -> None:
        if self.gone_since is None:
            self.gone_since = now

    def back(self) -> bool:
        """It is here again; whether it had been gone."""
        was_gone, self.gone_since = self.gone_since is not None, None
        self.reseat = self.reseat or was_gone
        return was_gone

    def given_up(self, now: float) -> bool:
        return self.gone_since is not None and now - self.gone_since >= self.grace

    def wait_s(self, now: float) -> float:
        """How long the loop may wait for an event before it must look at the grace again."""
        if self.gone_since is None:
            return 1.0
        return max(0.0, min(1.0, self.gone_since + self.grace - now))


def ask_seat(transport: Transport, settings: AgentSettings) -> Seat | None:
    """One join query; the seat, or None when no coordinator answered (GameError: refused)."""
    request = encode(JoinRequest(settings.game, settings.name))
    for raw in transport.ask(
        keys.join(settings.game, settings.name), request, settings.ask_timeout
    ):
        try:
            seat = read_seat(raw, settings)
        except StrategyError as exc:  # say so, so that the game does not wait for us
            decline(transport, settings, str(exc))
            raise
        if seat is not None:
            return seat
    return None


def decline(transport: Transport, settings: AgentSettings, reason: str) -> None:
    """Turn the seat down on `declined/<name>`, with the reason (cut to what is kept)."""
    declined = SeatDeclined(settings.game, settings.name, reason[:MAX_REASON])
    transport.publish(keys.declined(settings.game, settings.name), encode(declined))


def join_game(
    transport: Transport,
    inbox: Inbox,
    settings: AgentSettings,
    clock: Callable[[], float] = time.monotonic,
) -> Seat:
    """Ask for a seat until one is given, saying every SAY_EVERY s that it waits; GameError
    if refused or nobody answers in time (with `stay`: wait until stopped, a game that is
    over being a game still to come)."""
    waiting = Waiting(clock(), SAY_EVERY, math.inf if settings.stay else settings.join_timeout)
    limit = "until Ctrl-C" if settings.stay else f"of {settings.join_timeout:g}"
    while True:
        try:
            seat = ask_seat(transport, settings)
        except TooLate:
            if not settings.stay:
                raise
            seat = None  # the last game's coordinator, still saying goodbye
        if seat is not None:
            return seat
        now = clock()
        if waiting.over(now):
            raise no_coordinator(settings.game, settings.join_timeout)
        if (seconds := waiting.due(now)) is not None:
            say(settings, waiting_text(settings.game, seconds, limit))
        event = next_event(inbox, settings.retry)
        if isinstance(event, Stop):
            raise Stopped(event.reason)  # before the agent was seated


def say(settings: AgentSettings, line: str) -> None:
    """One line for the person at this robot's host (whatever the log level)."""
    print(agent_line(settings.name, line), file=sys.stderr, flush=True)


def read_seat(raw: bytes, settings: AgentSettings) -> Seat | None:
    """The seat in a join reply; GameError if refused; None (logged) if the reply is bad."""
    try:
        kind, data = kind_of(raw)
        check_envelope(data, kind, settings.game)
        if kind == JoinRefused.KIND:
            refused = build_message(JoinRefused, data, None)
            error = TooLate if refused.reason == GAME_OVER else GameError
            raise error(f"robot {settings.name!r} was refused a seat: {refused.reason}")
        reply = build_message(JoinReply, data, None)
    except MessageRejected as exc:
        log.warning("bad join reply: %s", exc)
        return None
    if reply.name != settings.name:
        log.warning("join reply for %r, not %r", reply.name, settings.name)
        return None
    take_strategies(settings, reply.params)
    say(settings, seated_text(settings.game, reply.id, reply.role, reply.x, reply.y))
    return Seat(
        reply.id, reply.token, reply.params, reply.names, keys.move(settings.game, reply.name)
    )


def take_strategies(settings: AgentSettings, params: Params) -> None:
    """Load the strategies this robot will play (its own, else the game's), before it
    takes its seat: a robot that cannot play them must not play another one silently."""
    escapee = settings.escapee or params.escapee
    chain = settings.chain or params.chain
    try:
        plugins.require(escapee, chain)
    except StrategyError as exc:
        raise StrategyError(f"robot {settings.name!r} cannot take its seat: {exc}") from None


def answer_state(
    transport: Transport, seat: Seat, settings: AgentSettings, data: dict[str, Any], last: LastMove
) -> None:
    """Decide and publish this robot's move for a new state (again for a repeated one)."""
    msg = build_message(StateMsg, data, seat.bounds)
    if msg.cycle < last.cycle:
        return  # an old state that arrived late
    if msg.cycle > last.cycle:
        state = msg.to_state(seat.params, seat.names)
        started = time.thread_time_ns()  # decide_us: the decision alone, not the decoding
        try:
            cell = decide(state, [seat.id], settings.escapee, settings.chain)[0]
        except StrategyError as exc:  # the robot stays; the coordinator counts a missed move
            log.warning("robot %s misses its move of cycle %d: %s", seat.id, msg.cycle, exc)
            last.cycle, last.payload = msg.cycle, b""
            return
        x, y = (int(v) for v in cell)
        took = (time.thread_time_ns() - started) // 1000
        move = MoveMsg(settings.game, msg.cycle, seat.id, seat.token, x, y, took)
        last.cycle, last.payload = msg.cycle, encode(move)
    if last.payload:
        transport.publish(seat.move_key, last.payload)


def on_feed(
    transport: Transport, seat: Seat, settings: AgentSettings, raw: bytes, last: LastMove
) -> GameOverMsg | None:
    """Act on a message of the state feed: a state to answer, or game over (returned)."""
    kind, data = kind_of(raw)
    check_envelope(data, kind, settings.game)
    if kind == GameOverMsg.KIND:
        return build_message(GameOverMsg, data, None)
    answer_state(transport, seat, settings, data, last)
    return None


def over_line(over: GameOverMsg, seat: Seat) -> str:
    """'game lab over at cycle 64: finished, 5 catches; fb1 caught at cycle 12 by fb3'."""
    result = over.result
    catches = [c for c in result.get("catches", []) if isinstance(c, dict)]
    how = "stopped" if over.aborted else "finished" if result.get("finished") else "not finished"
    names = seat.names

    def name(robot: object) -> str:
        return names[robot] if isinstance(robot, int) and 0 <= robot < len(names) else "?"

    mine = next((c for c in catches if c.get("caught") == seat.id), None)
    made = sum(c.get("by") == seat.id for c in catches)
    if mine is not None:
        fate = f"caught at cycle {mine.get('step')} by {name(mine.get('by'))}"
    else:
        fate = f"made {made} catch(es)" if made else "never caught"
    me = names[seat.id] if seat.id < len(names) else seat.id
    return over_text(over.game, over.cycle, f"{how}, {len(catches)} catch(es)", f"{me} {fate}")


def run_agent(
    transport: Transport,
    inbox: Inbox,
    settings: AgentSettings,
    clock: Callable[[], float] = time.monotonic,
) -> int:
    """Play robot `settings.name` until the game is over (with `stay`: game after game) or a
    Stop arrives; the exit code."""
    game = settings.game
    transport.subscribe(keys.state(game), inbox)  # states, then game over
    transport.watch(keys.coordinator(game), inbox)
    announced = False
    while True:
        try:
            seat = join_game(transport, inbox, settings, clock)
        except Stopped:
            return EXIT_OVER
        if not announced:  # one token for every game: the coordinator sees us present
            transport.announce(keys.alive(game, settings.name))
            announced = True
        over = play_game(transport, inbox, settings, seat, clock)
        if over is None:
            return EXIT_OVER
        if not isinstance(over, int):
            say(settings, over_line(over, seat))
        if not settings.stay:
            return EXIT_OVER if not isinstance(over, int) else over
        say(settings, next_game_text(game))


def play_game(
    transport: Transport,
    inbox: Inbox,
    settings: AgentSettings,
    seat: Seat,
    clock: Callable[[], float],
) -> GameOverMsg | int | None:
    """Play one game from `seat`: its game over, an exit code (the coordinator stayed away),
    or None (a Stop)."""
    game = settings.game
    feed = keys.state(game)
    last = LastMove()
    watch = CoordinatorWatch(settings.coordinator_grace)
    while True:
        if watch.given_up(clock()):
            say_given_up(settings)
            return EXIT_LOST
        if watch.reseat:
            try:
                seat, last = reseat(transport, settings, seat, last, watch)
            except GameError as exc:  # refused: the game is over, or another game took its id
                log.error("%s", exc)
                return EXIT_LOST
        event = next_event(inbox, watch.wait_s(clock()))
        if isinstance(event, Stop):
            return None
        if isinstance(event, Presence):
            on_coordinator_presence(watch, event.alive, game, clock())
            continue
        if not isinstance(event, Received) or event.key != feed:
            continue
        try:
            over = on_feed(transport, seat, settings, event.payload, last)
        except MessageRejected as exc:
            last.rejections.note(exc, event.key)
            continue
        if over is not None:
            return over


def say_given_up(settings: AgentSettings) -> None:
    log.error(
        "the coordinator of game %s has been gone for %g s (--coordinator-grace): "
        "giving up; restart it with the same command line (and --journal) to go on",
        settings.game,
        settings.coordinator_grace,
    )


def on_coordinator_presence(watch: CoordinatorWatch, alive: bool, game: str, now: float) -> None:
    if not alive:
        log.warning(
            "the coordinator of game %s is gone: waiting up to %g s for it to come back",
            game,
            watch.grace,
        )
        watch.left(now)
    elif watch.back():
        log.warning("the coordinator of game %s is back: asking for this robot's seat", game)


def reseat(
    transport: Transport,
    settings: AgentSettings,
    seat: Seat,
    last: LastMove,
    watch: CoordinatorWatch,
) -> tuple[Seat, LastMove]:
    """The seat again from a coordinator that came back; the old one until it answers.

    A new seat may carry a fresh token: the move cached for a repeated state is dropped,
    so the next state is answered under the new token.
    """
    if watch.gone_since is not None:
        return seat, last  # gone again: ask once it is back
    fresh = ask_seat(transport, settings)
    if fresh is None:
        return seat, last
    watch.reseat = False
    if fresh.id != seat.id:
        log.warning("robot %s now has id %d (was %d)", settings.name, fresh.id, seat.id)
    return fresh, LastMove(rejections=last.rejections)
