"""The XBee gateway: the radio link core on a real serial port. The seam for the Zenoh side.

Plain calls in, events out, no Zenoh::

    with Gateway.open("socket://127.0.0.1:9750", load_radio_config("robots.toml")) as gw:
        gw.start_game([("fb1", 0, 10, 12, "catcher"), ...])
        gw.run_until(lambda gw: gw.link.idle(), timeout_s=5)
        gw.send_moves(1, {"fb1": (1, 0), ...})
        done = gw.wait_cycle(1, timeout_s=5)        # {name: MoveDone | MoveFailed}

`poll()` does one round of I/O (read, decode, let the link react, write) and returns the
events of that round: `MoveDone`/`MoveFailed` per robot and cycle (cycle 0: the start),
`LinkHealth` after each job, `RadioReset`, `PortChanged`; `moves` keeps the latest results by
(robot, cycle). The port is the base-station radio in API mode 2 (or 1 with escaped=False).

A Gateway is not thread-safe: call it from one loop (the Zenoh side can feed that loop from a
channel). Nothing in it blocks for longer than one serial read timeout (5 ms) per poll.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import TypeAlias

from chaincatch.closing import Closing
from chaincatch.gateway.config import RadioConfig
from chaincatch.gateway.drivers import FirebirdMove
from chaincatch.gateway.link import (
    Event,
    LinkHealth,
    MoveDone,
    MoveFailed,
    RadioLink,
    StartInfo,
)
from chaincatch.gateway.port import ReopeningPort
from chaincatch.gateway.xbee import ATCommand, ATResponse, DecoderStats, StreamDecoder, encode

MAX_READS_PER_POLL = 64  # bounds one poll even when bytes keep coming
MAX_RESULTS_KEPT = 20_000  # `moves` forgets its oldest results beyond this (3000 cycles x 6)


@dataclass(frozen=True)
class PortChanged:
    """The serial port went down (`up` False, with the error) or came back."""

    up: bool
    error: str = ""


GatewayEvent: TypeAlias = Event | PortChanged


class Gateway(Closing):
    """A `RadioLink` driven over a `ReopeningPort`; a context manager."""

    def __init__(
        self,
        port: ReopeningPort,
        config: RadioConfig,
        *,
        escaped: bool = True,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.port, self.config, self._clock = port, config, clock
        self.link = RadioLink(config)
        self.decoder = StreamDecoder(escaped)
        self.escaped = escaped
        self.moves: dict[tuple[str, int], MoveDone | MoveFailed] = {}
        self._at_answers: dict[int, ATResponse] = {}
        self._was_up = False

    @classmethod
    def open(
        cls,
        url: str,
        config: RadioConfig,
        *,
        baud: int | None = None,
        escaped: bool = True,
        clock: Callable[[], float] = time.monotonic,
    ) -> Gateway:
        """Open the port at `url` (TransportError if it cannot be opened at all)."""
        port = ReopeningPort(url, baud or config.baud, clock=clock)
        port.open_strict()
        gateway = cls(port, config, escaped=escaped, clock=clock)
        gateway._was_up = True
        return gateway

    def close(self) -> None:
        self.port.close()

    # inputs -------------------------------------------------------------------------------

    def start_game(self, robots: Iterable[StartInfo], resume: bool = False) -> None:
        """Send each robot (name, id, x, y, role) its start packet; `resume`: in a game
        under way (a grid robot that has its start stays where it stands)."""
        self.link.start_game(list(robots), self._clock(), resume)
        self._flush()

    def send_moves(
        self,
        cycle: int,
        moves: dict[str, tuple[int, int]],
        roles: dict[str, str] | None = None,
    ) -> None:
        """Send one cycle's moves, {robot name: (dx, dy)}; `roles`: their roles after it."""
        self.link.send_moves(cycle, moves, self._clock(), roles)
        self._flush()

    def bring_back(
        self,
        name: str,
        cycle: int,
        stands: tuple[int, int],
        steps: Iterable[tuple[int, int]],
    ) -> None:
        """Corrective moves for a robot off its cell, before its next move (`RadioLink`)."""
        self.link.bring_back(name, cycle, stands, steps, self._clock())
        self._flush()

    def drive_back(self, name: str, cycle: int, plan: FirebirdMove, to: tuple[int, int]) -> None:
        """A Fire Bird's timed corrective move to cell `to`, before its next move."""
        self.link.drive_back(name, cycle, plan, to, self._clock())
        self._flush()

    # the loop -----------------------------------------------------------------------------

    def poll(self) -> list[GatewayEvent]:
        """One round of I/O: read what arrived, let the link react, write what it sends."""
        events: list[GatewayEvent] = []
        for _ in range(MAX_READS_PER_POLL):
            chunk = self.port.read()
            self._note_port(events)
            if not chunk:
                break
            now = self._clock()
            for frame in self.decoder.feed(chunk):
                if isinstance(frame, ATResponse):
                    self._at_answers[frame.frame_id] = frame
                else:
                    self.link.receive(frame, now)
        self.link.tick(self._clock())
        self._flush()
        self._note_port(events)
        events.extend(self.link.take_events())
        for event in events:
            if isinstance(event, MoveDone | MoveFailed):
                self.moves[(event.robot, event.cycle)] = event
        while len(self.moves) > MAX_RESULTS_KEPT:
            del self.moves[next(iter(self.moves))]
        return events

    def run_until(
        self,
        done: Callable[[Gateway], bool],
        timeout_s: float,
        on_event: Callable[[GatewayEvent], None] | None = None,
    ) -> bool:
        """Poll until `done(self)` or `timeout_s`; whether `done` came true."""
        deadline = self._clock() + timeout_s
        while self._clock() < deadline:
            for event in self.poll():
                if on_event is not None:
                    on_event(event)
            if done(self):
                return True
        return done(self)

    def wait_cycle(
        self, cycle: int, timeout_s: float, robots: Iterable[str] | None = None
    ) -> dict[str, MoveDone | MoveFailed]:
        """Poll until every robot (default: all) has its result for `cycle`, or the timeout.

        A robot without a result by then is missing from the answer: the coordinator
        reports it and the game goes on.
        """
        names = list(robots) if robots is not None else list(self.link.robots)
        self.run_until(lambda gw: all((n, cycle) in gw.moves for n in names), timeout_s)
        return {n: self.moves[(n, cycle)] for n in names if (n, cycle) in self.moves}

    def at_command(
        self, command: str, parameter: bytes = b"", timeout_s: float = 1.0
    ) -> ATResponse | None:
        """Ask the base-station module itself (e.g. "AP", "MY"); None if it does not answer."""
        frame_id = self.link.frame_ids.allocate("AT " + command, self._clock())
        self.port.write(encode(ATCommand(frame_id, command, parameter), self.escaped))
        try:
            self.run_until(lambda gw: frame_id in gw._at_answers, timeout_s)
        finally:
            self.link.frame_ids.release(frame_id)
        return self._at_answers.pop(frame_id, None)

    def health(self) -> dict[str, LinkHealth]:
        return self.link.health()

    @property
    def decoder_stats(self) -> DecoderStats:
        return self.decoder.stats

    # edges --------------------------------------------------------------------------------

    def _flush(self) -> None:
        frames = self.link.take_outgoing()
        if frames:
            # Frames written while the port is down are lost like frames lost in the air:
            # their status never comes and the link retries them.
            self.port.write(b"".join(encode(f, self.escaped) for f in frames))

    def _note_port(self, events: list[GatewayEvent]) -> None:
        up = self.port.is_up
        if up != self._was_up:
            self._was_up = up
            self.link.set_port_up(up, self._clock())
            events.append(PortChanged(up, "" if up else self.port.last_error))
