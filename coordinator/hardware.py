"""Hardware mode of the game: the coordinator's barrier that waits for the robots' "move done".

With robots behind an XBee gateway, the coordinator starts the next cycle only when every
robot has finished the move of this one. `HardwareBarrier` is a `CoordinatorSettings.barrier`:
called after a cycle's moves are applied and before the next state is published, it
publishes the cycle's `CycleGoal` (every robot's cell after the cycle) on
`chaincatch/<game>/gateway/goal`, then waits, at most `timeout_s`, for the gateway's
`MovesReport` of that cycle on `.../gateway/done`, publishing the goal again every
`resend_s` (a gateway that came late or lost a report answers the repeat).

A robot that failed its move, or has no result in the report, or a cycle without any
report in time, is logged and counted in `BarrierStats`; the game goes on either way, so
the game itself (and its trace) stays the one `simulate` plays.
"""

from __future__ import annotations

import logging
import queue
import time
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from chaincatch.coordinator.rules import Cycle
from chaincatch.errors import GameError
from chaincatch.gateway.wire import (
    CycleGoal,
    MovesReport,
    alive_key,
    decode_report,
    done_key,
    encode,
    goal_key,
)
from chaincatch.protocol.messages import MessageRejected, Rejections
from chaincatch.protocol.transport import Event, Inbox, Presence, Received, Transport, next_event

log = logging.getLogger("chaincatch.hardware")

Clock = Callable[[], float]


@dataclass
class BarrierStats:
    """What the barrier saw: cycles, reports, and each robot's misses and failures."""

    cycles: int = 0
    reported: int = 0  # cycles whose report came in time
    no_report: int = 0  # cycles that waited the whole timeout without any report
    failed: Counter[str] = field(default_factory=Counter)  # robot -> moves reported failed
    missing: Counter[str] = field(default_factory=Counter)  # robot -> cycles without its result
    wait_s: float = 0.0  # total time spent waiting for reports

    @property
    def missed(self) -> int:
        return sum(self.failed.values()) + sum(self.missing.values())

    def line(self) -> str:
        mean_ms = 1000 * self.wait_s / self.cycles if self.cycles else 0.0
        return (
            f"hardware: {self.cycles} cycle(s), {self.reported} reported, "
            f"{self.no_report} without a report, failed moves {dict(self.failed)}, "
            f"missing results {dict(self.missing)}, mean wait {mean_ms:.1f} ms"
        )


def judge(report: MovesReport | None, expected: frozenset[str]) -> tuple[dict[str, str], set[str]]:
    """The robots that failed (with the reason) and those without a result in `report`."""
    if report is None:
        return {}, set(expected)
    failed = dict(report.failed)
    return failed, set(expected - report.robots)


class HardwareBarrier:
    """The barrier of one game; `attach` it to a transport before the first cycle."""

    def __init__(
        self,
        timeout_s: float = 10.0,
        resend_s: float = 0.5,
        robots: Iterable[str] | None = None,
        clock: Clock = time.monotonic,
    ) -> None:
        self.timeout_s, self.resend_s, self.clock = timeout_s, resend_s, clock
        self.expected = frozenset(robots or ())  # empty: whoever the gateway reports on
        self.stats = BarrierStats()
        self.rejections = Rejections("hardware barrier")
        self.inbox: Inbox = queue.SimpleQueue()
        self.link: Transport | None = None
        self.game = ""

    def attach(self, link: Transport, game: str) -> None:
        """Listen for game `game`'s reports (and the gateway's token) on `link`."""
        self.link, self.game = link, game
        link.subscribe(done_key(game), self.inbox)
        link.watch(alive_key(game), self.inbox)

    def wait_for_gateway(self, timeout_s: float) -> None:
        """Block until the gateway's liveliness token is seen, or GameError."""
        deadline = self.clock() + timeout_s
        while self.clock() < deadline:
            event = next_event(self.inbox, deadline - self.clock())
            if isinstance(event, Presence) and event.alive:
                return
        raise GameError(
            f"no gateway of game {self.game!r} appeared within {timeout_s:g} s; "
            "start chaincatch gateway with the same --game and --connect"
        )

    def __call__(self, cycle: Cycle) -> None:
        if self.link is None:
            raise GameError("the hardware barrier was not attached to the game's transport")
        started = self.clock()
        step = cycle.state.step
        goal = encode(CycleGoal(self.game, step, tuple(map(tuple, cycle.state.positions.tolist()))))
        report = self._wait(step, goal)
        self._note(step, report)
        self.stats.cycles += 1
        self.stats.wait_s += self.clock() - started

    def _wait(self, step: int, goal: bytes) -> MovesReport | None:
        """The report of `step`, publishing the goal again every `resend_s`; None on timeout."""
        assert self.link is not None
        deadline = self.clock() + self.timeout_s
        while True:
            self.link.publish(goal_key(self.game), goal)
            resend_at = min(deadline, self.clock() + self.resend_s)
            while (now := self.clock()) < resend_at:
                report = self._report(next_event(self.inbox, resend_at - now), step)
                if report is not None:
                    return report
            if self.clock() >= deadline:
                return None

    def _report(self, event: Event | None, step: int) -> MovesReport | None:
        if not isinstance(event, Received):
            return None
        try:
            report = decode_report(event.payload, self.game)
        except MessageRejected as exc:
            self.rejections.note(exc, event.key)
            return None
        if report.failed and report.cycle != step:
            log.warning("gateway: cycle %d (late): failed %s", report.cycle, dict(report.failed))
        return report if report.cycle == step else None

    def _note(self, step: int, report: MovesReport | None) -> None:
        expected = self.expected or (report.robots if report else frozenset())
        failed, missing = judge(report, expected)
        if report is None:
            self.stats.no_report += 1
            log.warning(
                "cycle %d: no moves-done report from the gateway within %g s; the game goes on",
                step,
                self.timeout_s,
            )
        else:
            self.stats.reported += 1
        for robot, reason in sorted(failed.items()):
            self.stats.failed[robot] += 1
            log.warning(
                "cycle %d: robot %s did not finish its move (%s); the game goes on",
                step,
                robot,
                reason,
            )
        for robot in sorted(missing):
            self.stats.missing[robot] += 1
        if missing and report is not None:
            log.warning("cycle %d: no result for robot(s) %s", step, ", ".join(sorted(missing)))
