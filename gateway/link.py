"""The radio link core: moves to frames and frames to "move done", with no I/O and no clock.

`RadioLink` is fed plain calls (`start_game`, `send_moves`), the frames the base-station
radio delivers (`receive`) and the time (`tick(now)`); it answers with frames to write
(`take_outgoing`) and events (`take_events`). The serial port around it is
`gateway.gateway.Gateway`; the emulator's tests drive both.

Per robot it keeps one bounded queue of jobs (the start, then one job per cycle's move)
and one job in flight. A job is a list of radio transmissions (one for a grid robot, the
timed bytes of a Fire Bird move) and, for a grid robot, the reply that ends it.
Each transmission is retried with backoff on a failed or missing transmit status (and a
grid MOVE on a missing DONE: its sequence number makes the retry harmless) until
`max_attempts`; then the job fails and the robot is reported unreachable until a
transmission to it succeeds again. An acknowledged status does not reset the count of a
grid MOVE: a missing DONE after it is one more failed attempt of the same move. A radio reset (modem status 0/1) or a port that comes
back re-sends what was in flight, as its status or reply may have been lost.

Every job ends in exactly one event: `MoveDone` or `MoveFailed` (cycle 0 is the start).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field, replace

from chaincatch.errors import ConfigError, GameError, ProtocolError
from chaincatch.gateway.config import FrameFlavour, RadioConfig, RetryPolicy, RobotConfig
from chaincatch.gateway.drivers import (
    STOP,
    FirebirdMove,
    GridDone,
    GridHello,
    GridMessage,
    GridMove,
    GridResume,
    GridStart,
    GridStarted,
    GridStreamDecoder,
    encode_grid,
    firebird_move,
)
from chaincatch.gateway.xbee import (
    TX_SUCCESS,
    UNKNOWN_16,
    UNKNOWN_64,
    AnyFrame,
    ModemStatus,
    ReceivePacket,
    RX16Packet,
    RX64Packet,
    TransmitRequest,
    TransmitStatus,
    TX16Request,
    TX64Request,
    TXStatus,
    tx_status_name,
)
from chaincatch.protocol.state import ROLE_NAMES

START_CYCLE = 0  # the job that carries the start packet
StartInfo = tuple[str, int, int, int, str]  # a robot's start: name, id, x, y, role


# --- events --------------------------------------------------------------------------------


@dataclass(frozen=True)
class MoveDone:
    """The robot finished the move of `cycle` (0: took its start) and stands at `cell`."""

    robot: str
    cycle: int
    cell: tuple[int, int]


@dataclass(frozen=True)
class MoveFailed:
    """The move of `cycle` (0: the start) was not delivered; `reason` says why."""

    robot: str
    cycle: int
    reason: str


@dataclass(frozen=True)
class LinkHealth:
    """One robot's link counters, as the monitor shows them."""

    robot: str
    sent: int = 0  # transmissions written to the port
    acked: int = 0  # transmit status "success"
    retries: int = 0
    failures: int = 0  # attempts that failed: a bad status or none in time
    moves_done: int = 0
    moves_failed: int = 0
    restarts: int = 0  # grid robots that said HELLO and got their start again
    replies: int = 0  # robot bytes received: echoes or grid replies
    last_status: str = ""
    unreachable: bool = False
    queued: int = 0


@dataclass(frozen=True)
class RadioReset:
    """The base-station module reported a reset (modem status 0 or 1)."""

    status: int


Event = MoveDone | MoveFailed | LinkHealth | RadioReset


# --- jobs ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Transmission:
    """Bytes for one robot, sent `delay_s` after the previous one was acknowledged."""

    payload: bytes
    delay_s: float = 0.0


@dataclass(frozen=True)
class Job:
    """A start or a move: its transmissions, the cell it ends in, the grid reply that ends it.

    A `silent` job (a start sent again to a robot that said HELLO, a corrective move that
    brings a stray back) reports no MoveDone or MoveFailed of its own: the game already had
    its start, and the cycle's own move reports for its corrections.
    """

    cycle: int
    transmissions: tuple[Transmission, ...]
    cell: tuple[int, int]
    reply: ReplyKey | None = None
    silent: bool = False
    fallback: bytes | None = None  # sent instead after an unanswered delivery (a RESUME's START)


ReplyKey = tuple[int, int, int]  # grid message type, robot id, move seq (0 for STARTED)


def reply_key(message: GridMessage) -> ReplyKey | None:
    if isinstance(message, GridStarted):
        return (message.TYPE, message.robot_id, 0)
    if isinstance(message, GridDone):
        return (message.TYPE, message.robot_id, message.seq)
    return None


WAIT_SEND, WAIT_STATUS, WAIT_REPLY = "send", "status", "reply"


@dataclass
class InFlight:
    """Where the job in flight stands."""

    job: Job
    started_at: float
    step: int = 0
    phase: str = WAIT_SEND
    due_at: float = 0.0  # WAIT_SEND: when to send; WAIT_STATUS/WAIT_REPLY: deadline
    attempts: int = 0
    frame_id: int = 0
    sent_at: float = 0.0
    first_due: float = 0.0  # when the current transmission was first due
    late_s: float = 0.0  # the most a timed command went out after its time
    uncertain: bool = False  # a command may have arrived earlier than its status says
    reply_cell: tuple[int, int] | None = None  # where a grid robot says it stands

    @property
    def complete(self) -> bool:
        """A grid reply ends the job (it proves delivery); otherwise the last status does."""
        if self.job.reply is not None:
            return self.reply_cell is not None
        return self.step >= len(self.job.transmissions)


class FrameIds:
    """Frame ids 1..255 handed out round robin, never two in use at once (0: no status).

    An id whose status did not come (or is no longer wanted) is retired for a while
    instead of reused, so that a late status is never taken for another transmission's.
    """

    def __init__(self) -> None:
        self._next = 1
        self._owners: dict[int, str] = {}
        self._retired: dict[int, float] = {}  # frame id -> retired until

    def allocate(self, owner: str, now: float) -> int:
        for _ in range(255):
            frame_id, self._next = self._next, self._next % 255 + 1
            if frame_id in self._owners or self._retired.get(frame_id, now) > now:
                continue
            self._retired.pop(frame_id, None)
            self._owners[frame_id] = owner
            return frame_id
        raise GameError("all 255 frame ids are waiting for a status: too many robots")

    def owner(self, frame_id: int) -> str | None:
        return self._owners.get(frame_id)

    def release(self, frame_id: int) -> None:
        self._owners.pop(frame_id, None)

    def retire(self, frame_id: int, until: float) -> None:
        if self._owners.pop(frame_id, None) is not None:
            self._retired[frame_id] = until

    def is_retired(self, frame_id: int, now: float) -> bool:
        return self._retired.get(frame_id, now) > now


# --- one robot -----------------------------------------------------------------------------


@dataclass
class RobotLink:
    """One robot's queue, job in flight, driver state and counters."""

    config: RobotConfig
    robot_id: int = 0
    cell: tuple[int, int] = (0, 0)  # where the robot will be after its queued jobs
    heading: int = 0
    seq: int = 0
    queue: deque[Job] = field(default_factory=deque)
    in_flight: InFlight | None = None
    start: GridStart | None = None
    role: str = ""  # the robot's role in the game now (its start's, until a goal says)
    confirmed_cell: tuple[int, int] = (0, 0)  # where the robot said it stands, last time
    health: LinkHealth = field(default_factory=lambda: LinkHealth(""))
    replies: GridStreamDecoder = field(default_factory=GridStreamDecoder)

    def count(self, **changes: int | str | bool) -> None:
        values = {
            k: getattr(self.health, k) + v if isinstance(v, int) and not isinstance(v, bool) else v
            for k, v in changes.items()
        }
        self.health = replace(self.health, **values)  # type: ignore[arg-type]

    def start_job(self, robot_id: int, x: int, y: int, role: str, resume: bool = False) -> Job:
        """The start on (x, y); `resume` (a game under way): a grid robot that still has
        its start stays where it stands, and the job ends on the cell it says."""
        self.robot_id, self.cell, self.heading = robot_id, (x, y), self.config.heading
        self.seq, self.confirmed_cell, self.role = 0, (x, y), role
        if self.config.driver == "grid":
            self.start = GridStart(robot_id, x, y, role, self.config.heading)
            start = encode_grid(self.start)
            reply = (GridStarted.TYPE, robot_id, 0)
            if not resume:
                return Job(START_CYCLE, (Transmission(start),), (x, y), reply)
            # Firmware older than RESUME ignores it: after a RESUME delivered twice and not
            # answered (once may be a lost reply), the START goes instead, as before RESUME.
            packet = encode_grid(GridResume(robot_id, x, y, role, self.config.heading))
            return Job(START_CYCLE, (Transmission(packet),), (x, y), reply, fallback=start)
        # The stock firmware has no start packet: a stop proves the link and halts the robot.
        return Job(START_CYCLE, (Transmission(STOP),), (x, y))

    def restart_job(self) -> Job | None:
        """The start again, at the last cell the robot confirmed, with the role it has in
        the game now (after a HELLO)."""
        if self.start is None:
            return None
        x, y = self.confirmed_cell
        self.start = replace(self.start, x=x, y=y, role=self.role or self.start.role)
        reply = (GridStarted.TYPE, self.robot_id, 0)
        return Job(
            START_CYCLE, (Transmission(encode_grid(self.start)),), (x, y), reply, silent=True
        )

    def move_job(self, cycle: int, dx: int, dy: int) -> Job:
        if dx not in (-1, 0, 1) or dy not in (-1, 0, 1):
            raise ProtocolError(f"move ({dx}, {dy}) is more than one cell")
        cell = (self.cell[0] + dx, self.cell[1] + dy)
        self.cell = cell
        if (dx, dy) == (0, 0):
            return Job(cycle, (), cell)
        if self.config.driver == "grid":
            self.seq = self.seq % 0xFFFF + 1
            move = GridMove(self.robot_id, self.seq, dx, dy)
            reply = (GridDone.TYPE, self.robot_id, self.seq)
            return Job(cycle, (Transmission(encode_grid(move)),), cell, reply)
        return self.timed_job(cycle, firebird_move(dx, dy, self.heading, self.config.calibration))

    def timed_job(self, cycle: int, plan: FirebirdMove, silent: bool = False) -> Job:
        """A Fire Bird's timed bytes as a job that ends on `cell` (where it will then be)."""
        self.heading = plan.heading
        times = [c.at_s for c in plan.commands]
        gaps = [t - prev for prev, t in zip([0.0, *times], times, strict=False)]
        return Job(
            cycle,
            tuple(Transmission(c.command, gap) for c, gap in zip(plan.commands, gaps, strict=True)),
            self.cell,
            silent=silent,
        )


# --- the link ------------------------------------------------------------------------------


class RadioLink:
    """Every robot's link over one base-station radio; see the module docstring."""

    def __init__(self, config: RadioConfig) -> None:
        self.config = config
        self.policy: RetryPolicy = config.policy
        self.frames: FrameFlavour = config.frames
        self.robots = {
            r.name: RobotLink(r, health=LinkHealth(r.name), heading=r.heading)
            for r in config.robots
        }
        self.frame_ids = FrameIds()
        self.port_up = True
        self.stray_frames = 0  # statuses for no transmission, RX from unknown senders
        self.late_statuses = 0  # statuses that came after their transmission was given up
        self._outgoing: list[AnyFrame] = []
        self._events: list[Event] = []
        self._now = 0.0
        self._by64 = {r.address64: r.name for r in config.robots if r.address64 is not None}
        self._by16 = {r.address16: r.name for r in config.robots if r.address16 is not None}

    # inputs --------------------------------------------------------------------------------

    def start_game(self, robots: Iterable[StartInfo], now: float, resume: bool = False) -> None:
        """Queue each robot's start: (name, id, x, y, role); `resume`: of a game under way
        (a grid robot that has its start stays where it stands, and its result says where)."""
        self._now = now
        for name, robot_id, x, y, role in robots:
            link = self._robot(name)
            self._abandon(link, "a new game started")
            self._enqueue(link, link.start_job(robot_id, x, y, role, resume), now)
        self.tick(now)

    def send_moves(
        self,
        cycle: int,
        moves: dict[str, tuple[int, int]],
        now: float,
        roles: dict[str, str] | None = None,
    ) -> None:
        """Queue one cycle's moves, {robot name: (dx, dy)}; `roles`: their roles after it."""
        self._now = now
        for name, role in (roles or {}).items():
            if name in self.robots and role in ROLE_NAMES:
                self.robots[name].role = role
        for name, (dx, dy) in moves.items():
            link = self.robots.get(name)
            if link is None:
                self._events.append(MoveFailed(name, cycle, "unknown-robot"))
                continue
            try:
                job = link.move_job(cycle, dx, dy)
            except ProtocolError as exc:  # not a one-cell move: the coordinator's mistake
                self._events.append(MoveFailed(name, cycle, f"bad move: {exc}"))
                continue
            self._enqueue(link, job, now)
        self.tick(now)

    def bring_back(
        self,
        name: str,
        cycle: int,
        stands: tuple[int, int],
        steps: Iterable[tuple[int, int]],
        now: float,
    ) -> None:
        """Robot `name` stands on `stands` (seen there, or its own word), off the game's
        cell: queue `steps`, one-cell corrective moves, before whatever is sent next. They
        report nothing of their own (the cycle's move after them does)."""
        self._now = now
        link = self._robot(name)
        link.cell = stands
        for dx, dy in steps:
            self._enqueue(link, replace(link.move_job(cycle, dx, dy), silent=True), now)
        self.tick(now)

    def drive_back(
        self, name: str, cycle: int, plan: FirebirdMove, to: tuple[int, int], now: float
    ) -> None:
        """A Fire Bird seen off its cell (or its heading) gets `plan`, timed bytes from where
        it was seen to `to` (`drivers.firebird_goto`), before whatever is sent next; like
        `bring_back`'s moves it reports nothing of its own."""
        self._now = now
        link = self._robot(name)
        link.cell = to
        self._enqueue(link, link.timed_job(cycle, plan, silent=True), now)
        self.tick(now)

    def receive(self, frame: AnyFrame, now: float) -> None:
        """A frame the base-station radio delivered."""
        self._now = now
        if isinstance(frame, TransmitStatus | TXStatus):
            self._on_status(frame.frame_id, frame.status, now)
        elif isinstance(frame, ReceivePacket):
            name = self._by64.get(frame.source64) or self._by16.get(frame.source16)
            self._on_data(name, frame.data, now)
        elif isinstance(frame, RX64Packet):
            self._on_data(self._by64.get(frame.source64), frame.data, now)
        elif isinstance(frame, RX16Packet):
            self._on_data(self._by16.get(frame.source16), frame.data, now)
        elif isinstance(frame, ModemStatus) and frame.is_reset:
            self._events.append(RadioReset(frame.status))
            self._resend_in_flight(now)
        self.tick(now)

    def set_port_up(self, up: bool, now: float) -> None:
        """The serial port went away or came back; what was in flight is sent again."""
        self._now = now
        if up == self.port_up:
            return
        self.port_up = up
        self._resend_in_flight(now)
        self.tick(now)

    def tick(self, now: float) -> None:
        """Let time pass: send what is due, time out what waited too long."""
        self._now = now
        for link in self.robots.values():
            self._advance(link, now)

    # outputs -------------------------------------------------------------------------------

    def take_outgoing(self) -> list[AnyFrame]:
        out, self._outgoing = self._outgoing, []
        return out

    def take_events(self) -> list[Event]:
        out, self._events = self._events, []
        return out

    def health(self) -> dict[str, LinkHealth]:
        return {
            name: replace(link.health, queued=len(link.queue)) for name, link in self.robots.items()
        }

    def next_deadline(self) -> float | None:
        """The earliest time `tick` has something to do, None when every robot is idle."""
        times = [link.in_flight.due_at for link in self.robots.values() if link.in_flight]
        return min(times, default=None)

    def idle(self) -> bool:
        return all(link.in_flight is None and not link.queue for link in self.robots.values())

    # the job state machine -----------------------------------------------------------------

    def _robot(self, name: str) -> RobotLink:
        link = self.robots.get(name)
        if link is None:
            raise ConfigError(f"robot {name!r} is not in the robot config file: add it there")
        return link

    def _enqueue(self, link: RobotLink, job: Job, now: float) -> None:
        if len(link.queue) >= self.policy.queue_limit:
            self._finish(link, job, f"queue-full ({self.policy.queue_limit} moves waiting)")
            return
        link.queue.append(job)

    def _advance(self, link: RobotLink, now: float) -> None:
        for _ in range(len(link.queue) + 2):  # bounded: each pass finishes a job or waits
            if link.in_flight is None:
                if not link.queue:
                    return
                link.in_flight = InFlight(link.queue.popleft(), started_at=now, due_at=now)
            flight = link.in_flight
            if now - flight.started_at > self.policy.job_timeout_s:
                self._fail(link, f"timeout after {self.policy.job_timeout_s:g} s")
                continue
            if flight.complete:
                self._finish(link, flight.job, None, flight.reply_cell)
                continue
            if now < flight.due_at:
                return
            if flight.phase == WAIT_SEND:
                self._transmit(link, flight, now)
                return
            if flight.phase == WAIT_STATUS:
                self._retire(flight, now)
                flight.uncertain = True  # it may have arrived, with its status lost
            self._attempt_failed(
                link, flight, "no status" if flight.phase == WAIT_STATUS else "no reply", now
            )
            if link.in_flight is flight:
                return

    def _transmit(self, link: RobotLink, flight: InFlight, now: float) -> None:
        if not self.port_up:
            return  # stays due: sent at the first tick after the port is back
        flight.frame_id = self.frame_ids.allocate(link.config.name, now)
        if flight.step > 0:
            flight.late_s = max(flight.late_s, now - flight.first_due)
        payload = flight.job.transmissions[flight.step].payload
        self._outgoing.append(self._frame_for(link.config, flight.frame_id, payload))
        flight.phase, flight.due_at = WAIT_STATUS, now + self.policy.status_timeout_s
        flight.sent_at = now
        link.count(sent=1)

    def _frame_for(self, robot: RobotConfig, frame_id: int, payload: bytes) -> AnyFrame:
        if self.frames == "zigbee":
            dest64 = robot.address64 if robot.address64 is not None else UNKNOWN_64
            dest16 = robot.address16 if robot.address16 is not None else UNKNOWN_16
            return TransmitRequest(frame_id, dest64, payload, dest16)
        if robot.address16 is not None and robot.address16 != UNKNOWN_16:
            return TX16Request(frame_id, robot.address16, payload)
        assert robot.address64 is not None  # RobotConfig requires one of the two
        return TX64Request(frame_id, robot.address64, payload)

    def _on_status(self, frame_id: int, status: int, now: float) -> None:
        owner = self.frame_ids.owner(frame_id)
        link = self.robots.get(owner) if owner else None
        flight = link.in_flight if link else None
        if (
            link is None
            or flight is None
            or flight.phase != WAIT_STATUS
            or (flight.frame_id != frame_id)
        ):
            if self.frame_ids.is_retired(frame_id, now):
                self.late_statuses += 1
            else:
                self.stray_frames += 1
            return
        self.frame_ids.release(frame_id)
        link.count(last_status=tx_status_name(status))
        if status != TX_SUCCESS:
            link.count(failures=1)
            self._attempt_failed(link, flight, tx_status_name(status), now, counted=True)
            return
        self._delivered(link, flight, now)

    def _delivered(self, link: RobotLink, flight: InFlight, now: float) -> None:
        """The transmission in flight arrived: on to the next one, or wait for the reply."""
        link.count(acked=1, unreachable=False)
        flight.step += 1
        if flight.step < len(flight.job.transmissions):
            flight.attempts = 0  # the next transmission has attempts of its own
            # Timed from send to send: both bytes take the same way to the robot.
            flight.first_due = flight.sent_at + flight.job.transmissions[flight.step].delay_s
            flight.phase, flight.due_at = WAIT_SEND, max(now, flight.first_due)
        else:
            # The attempts carry on: a move acknowledged but never done (no DONE) is the
            # same move failing again, with the same growing backoff and the same limit.
            flight.phase, flight.due_at = WAIT_REPLY, now + self.policy.reply_timeout_s

    def _retire(self, flight: InFlight, now: float) -> None:
        self.frame_ids.retire(flight.frame_id, now + 2 * self.policy.status_timeout_s)

    def _attempt_failed(
        self, link: RobotLink, flight: InFlight, reason: str, now: float, counted: bool = False
    ) -> None:
        if not counted:
            link.count(failures=1, last_status=reason)
        flight.attempts += 1
        if flight.attempts >= self.policy.max_attempts:
            link.count(unreachable=True)
            self._fail(link, f"unreachable: {reason} after {flight.attempts} attempts")
            return
        if flight.phase == WAIT_REPLY:
            flight.step -= 1  # a grid move without DONE is sent again, same seq
            if flight.job.fallback is not None and (
                flight.attempts >= 2 or flight.attempts == self.policy.max_attempts - 1
            ):  # delivered twice (or for the last time) and not understood: the older way
                fallback = (Transmission(flight.job.fallback),)
                flight.job = replace(flight.job, transmissions=fallback, fallback=None)
        link.count(retries=1)
        flight.phase, flight.due_at = WAIT_SEND, now + self.policy.backoff(flight.attempts)

    def _on_data(self, name: str | None, data: bytes, now: float) -> None:
        link = self.robots.get(name) if name else None
        if link is None:
            self.stray_frames += 1
            return
        link.count(replies=1)
        flight = link.in_flight
        if link.config.driver == "firebird":
            # The stock firmware echoes every byte: an echo is as good as a lost status.
            if (
                flight is not None
                and flight.phase == WAIT_STATUS
                and (flight.job.transmissions[flight.step].payload in data)
            ):
                self._retire(flight, now)
                self._delivered(link, flight, now)
            return
        for message in link.replies.feed(data):
            if isinstance(message, GridHello):
                self._on_hello(link)
            elif (
                flight is not None
                and flight.job.reply is not None
                and (reply_key(message) == flight.job.reply)
            ):
                assert isinstance(message, GridStarted | GridDone)
                flight.reply_cell = (message.x, message.y)

    def _on_hello(self, link: RobotLink) -> None:
        """A grid robot lost its start (it rebooted): send it again before anything else.

        A move in flight is reported failed: whether it happened before the reboot is unknown.
        """
        restart = link.restart_job()
        flight = link.in_flight
        if restart is None or (flight is not None and flight.job.cycle == START_CYCLE):
            return  # no game yet, or a start already on its way
        link.count(restarts=1)
        if flight is not None:
            self._finish(link, flight.job, "robot restarted: this move may not have happened")
        link.queue.appendleft(restart)

    def _resend_in_flight(self, now: float) -> None:
        for link in self.robots.values():
            flight = link.in_flight
            if flight is None or flight.phase == WAIT_SEND:
                continue  # not sent yet: goes out as soon as the port is up
            if flight.phase == WAIT_STATUS:
                self._retire(flight, now)
                flight.uncertain = True
            else:
                flight.step -= 1
            link.count(retries=1)
            flight.phase, flight.due_at = WAIT_SEND, now

    def _abandon(self, link: RobotLink, reason: str) -> None:
        if link.in_flight is not None:
            self._finish(link, link.in_flight.job, reason)
        while link.queue:
            self._finish(link, link.queue.popleft(), reason)

    def _timing_failure(self, link: RobotLink, flight: InFlight) -> str | None:
        """A Fire Bird move whose timed bytes went out late has moved too far or too little."""
        if link.config.driver != "firebird" or not flight.job.transmissions:
            return None
        tolerance = link.config.calibration.tolerance_s
        if flight.uncertain:
            return "timing uncertain: a command's status was lost, the robot may be off its cell"
        if flight.late_s > tolerance:
            return f"timing: a command went out {flight.late_s:.3f} s late (> {tolerance:g} s)"
        return None

    def _fail(self, link: RobotLink, reason: str) -> None:
        flight = link.in_flight
        assert flight is not None
        if link.config.driver == "firebird" and self.port_up:
            # A stock robot keeps driving until told otherwise: one status-less stop.
            self._outgoing.append(self._frame_for(link.config, 0, STOP))
        self._finish(link, flight.job, reason)

    def _finish(
        self, link: RobotLink, job: Job, failure: str | None, cell: tuple[int, int] | None = None
    ) -> None:
        flight = link.in_flight
        if flight is not None and flight.job is job:
            if flight.phase == WAIT_STATUS:
                self._retire(flight, self._now)
                if failure is None:  # a grid reply beat the status: delivered
                    link.count(acked=1, unreachable=False)
            link.in_flight = None
            failure = failure or self._timing_failure(link, flight)
        if failure is None:
            link.confirmed_cell = cell or job.cell
            if job.cycle == START_CYCLE and not link.queue:  # a resumed robot: where it is
                link.cell = link.confirmed_cell
        if job.silent:  # a start sent again: the game already had its result
            pass
        elif failure is None:
            link.count(moves_done=1)
            self._events.append(MoveDone(link.config.name, job.cycle, link.confirmed_cell))
        else:
            link.count(moves_failed=1)
            self._events.append(MoveFailed(link.config.name, job.cycle, failure))
        self._events.append(replace(link.health, queued=len(link.queue)))


__all__ = [
    "START_CYCLE",
    "Event",
    "LinkHealth",
    "MoveDone",
    "MoveFailed",
    "RadioLink",
    "RadioReset",
]
