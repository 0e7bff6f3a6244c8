"""The hub between a frame source and the viewers: latest state per viewer, no queueing.

`Hub.publish(frame)` checks a frame against its game's record and hands it to every
subscription that follows that game. A subscription is a mailbox, not a queue: a step
frame replaces the step frame still waiting for the same game (the two are merged, so
catches, rejected catches and missed moves are kept), a game list or a camera frame
(poses, image) replaces the one of its kind still waiting, while header and result frames
always wait their turn. A viewer that cannot keep up therefore sees fewer cycles,
never stale ones, and never loses an event of the timeline.

Thread-safe; no I/O. The server (server.py) and the terminal view read subscriptions.
"""

from __future__ import annotations

import json
import threading
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

from chaincatch.errors import ProtocolError
from chaincatch.monitor.frames import (
    CAMERA_TYPES,
    Frame,
    fold_into,
    frame_type,
    game_of,
    merge_steps,
)
from chaincatch.monitor.record import GameRecord, start_record

GAMES = "games"  # the kind of the game-list message (not a trace frame)
LATEST_ONLY = (GAMES, *CAMERA_TYPES)  # a newer one replaces the one still waiting


@dataclass(frozen=True, eq=False)
class Outgoing:
    """A message for viewers: its kind, its game, its frame; encoded once, shared."""

    kind: str
    game: str | None
    frame: Frame
    folded: bool = False  # a step frame merged here: its event lists are this mailbox's own

    @cached_property
    def data(self) -> bytes:
        return json.dumps(self.frame, separators=(",", ":")).encode()


@dataclass
class Counters:
    """What a subscription was offered, sent and had to fold into a later frame."""

    offered: int = 0
    taken: int = 0
    coalesced: int = 0


class Subscription:
    """One viewer's mailbox; `take()` empties it, waiting until something is there."""

    def __init__(self, hub: Hub, game: str | None) -> None:
        self._hub = hub
        self.game = game
        self.counters = Counters()
        self._pending: list[Outgoing] = []
        self._closed = False

    def wants(self, game: str) -> bool:
        return self.game == game

    def offer(self, message: Outgoing) -> None:
        """Add a message (the hub holds its lock)."""
        self.counters.offered += 1
        if message.kind in LATEST_ONLY:
            for index, waiting in enumerate(self._pending):
                if waiting.kind == message.kind and waiting.game == message.game:
                    self._pending[index] = message
                    self.counters.coalesced += 1
                    return
        elif message.kind == "step":
            for index in range(len(self._pending) - 1, -1, -1):
                waiting = self._pending[index]
                if waiting.game != message.game or waiting.kind in LATEST_ONLY:
                    continue
                if waiting.kind != "step":
                    break  # a header or result: the order of this game must hold
                self._pending[index] = _merged(waiting, message)
                self.counters.coalesced += 1
                return
        self._pending.append(message)

    def take(self, timeout: float | None = None) -> list[Outgoing] | None:
        """The waiting messages ([] on timeout), or None once closed."""
        with self._hub.changed:
            if not self._pending and not self._closed:
                self._hub.changed.wait(timeout)
            if self._closed:
                return None
            taken, self._pending = self._pending, []
            self.counters.taken += len(taken)
            return taken

    def close(self) -> None:
        self._hub.unsubscribe(self)

    def _mark_closed(self) -> None:
        self._closed = True

    def __enter__(self) -> Subscription:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _merged(waiting: Outgoing, message: Outgoing) -> Outgoing:
    """The step still waiting and the new one as one; folded in place into a frame this
    mailbox made already (a viewer that stalls for hours costs each step its own events)."""
    fold = fold_into if waiting.folded else merge_steps
    return Outgoing("step", message.game, fold(waiting.frame, message.frame), folded=True)


@dataclass
class Hub:
    """Every game of a source and every viewer; `publish` from one thread, read from many."""

    games: dict[str, GameRecord] = field(default_factory=dict)
    rejected_frames: int = 0
    last_error: str = ""
    changed: threading.Condition = field(default_factory=threading.Condition)
    _subscriptions: list[Subscription] = field(default_factory=list)
    _closed: bool = False

    def publish(self, frame: Any) -> None:
        """Check and record a frame, then offer it to its game's viewers.

        A frame that does not fit (malformed, out of order) raises ProtocolError and
        changes nothing; the caller counts it and goes on.
        """
        with self.changed:
            kind = frame_type(frame)
            game = game_of(frame)
            if "game" not in frame:
                frame = {**frame, "game": game}  # viewers always learn the game id
            new_game = kind == "header"
            changed = False
            if new_game:
                self.games[game] = start_record(frame)
            elif game not in self.games:
                raise ProtocolError(f"game {game!r}: a {kind} frame before its header")
            else:
                record = self.games[game]
                before = (record.trap_since is not None, record.over)
                frame = record.apply(frame)
                changed = before != (record.trap_since is not None, record.over)
                if kind == "step":
                    frame = record.annotated(frame)
            self._offer(game, Outgoing(kind, game, frame))
            if new_game or changed:
                self._offer_games()
            self.changed.notify_all()

    def publish_or_count(self, frame: Any) -> bool:
        """`publish`, counting a bad frame instead of raising; True if it was taken."""
        try:
            self.publish(frame)
        except ProtocolError as exc:
            with self.changed:
                self.rejected_frames += 1
                self.last_error = str(exc)
            return False
        return True

    def subscribe(self, game: str | None = None) -> Subscription:
        """A mailbox for one game (None: the newest game, or the first to appear)."""
        with self.changed:
            subscription = Subscription(self, game or self.newest_game())
            self._subscriptions.append(subscription)
            subscription.offer(self._games_message())
            if subscription.game in self.games:
                for frame in self.games[subscription.game].catch_up():
                    subscription.offer(Outgoing(frame["type"], subscription.game, frame))
            if self._closed:
                subscription._mark_closed()
            return subscription

    def unsubscribe(self, subscription: Subscription) -> None:
        with self.changed:
            if subscription in self._subscriptions:
                self._subscriptions.remove(subscription)
            subscription._mark_closed()
            self.changed.notify_all()

    @property
    def viewers(self) -> int:
        with self.changed:
            return len(self._subscriptions)

    def waiting(self) -> int:
        """Messages offered to viewers and not taken yet (0: every viewer is up to date)."""
        with self.changed:
            return sum(len(s._pending) for s in self._subscriptions)

    def newest_game(self) -> str | None:
        return next(reversed(self.games), None)

    def game_list(self) -> list[dict[str, Any]]:
        with self.changed:  # an RLock: safe to call with the lock held
            return [record.summary() for record in self.games.values()]

    def close(self) -> None:
        """Wake and close every subscription (the server is stopping)."""
        with self.changed:
            self._closed = True
            for subscription in self._subscriptions:
                subscription._mark_closed()
            self._subscriptions.clear()
            self.changed.notify_all()

    def _offer(self, game: str, message: Outgoing) -> None:
        for subscription in self._subscriptions:
            if subscription.game is None and message.kind == "header":
                subscription.game = game  # a viewer that waited for any game takes this one
            if subscription.wants(game):
                subscription.offer(message)

    def _games_message(self) -> Outgoing:
        return Outgoing(GAMES, None, {"type": GAMES, "games": self.game_list()})

    def _offer_games(self) -> None:
        message = self._games_message()
        for subscription in self._subscriptions:
            subscription.offer(message)
