"""What the monitor knows of one game: its header, its latest cycle and its whole timeline.

A `GameRecord` takes the frames of one game in order and keeps what a viewer that joins
late needs: the header, the latest step frame, every catch and rejected catch so far, the
missed moves per agent, the result, and whether the game is trapped in a two-cycle loop. `catch_up()` turns that into the frames a new
viewer is sent, so that the page and the terminal view build their timeline the same way
whether they watched from the start or not. Pure: no clock, no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from chaincatch.errors import ChainCatchError, ProtocolError
from chaincatch.monitor.frames import (
    CAMERA_TYPES,
    Frame,
    check_camera,
    check_header,
    check_result,
    check_step,
    frame_type,
    game_of,
    merge_steps,
)
from chaincatch.protocol.params import Params
from chaincatch.protocol.state import NO_AGENT, ROLE_CODES, GameState
from chaincatch.protocol.trap import TrapWatch

# Steps in a row, each after the one before, that all come behind the record's latest: the
# game's own feed, after a step far ahead that was not (forged, or a coordinator's restart
# replaying a journal). The record takes them and follows the game again.
RESYNC = 3


class FrameTrapWatch:
    """The engine's trap detection (protocol/trap.py: a lasting two-cycle loop) on frames.

    Off (always None) for a header whose params this release cannot read.
    """

    def __init__(self, header: Frame) -> None:
        self._watch = TrapWatch()
        try:
            self._params: Params | None = Params.from_dict(dict(header["params"]))
        except (ChainCatchError, TypeError, ValueError):
            self._params = None

    def see(self, frame: Frame) -> int | None:
        """The first cycle of the loop the game is trapped in, or None."""
        if self._params is None:
            return None
        state = GameState(
            params=self._params,
            step=frame["step"],
            positions=np.asarray(frame["positions"], dtype=np.int64),
            roles=np.asarray([ROLE_CODES[role] for role in frame["roles"]], dtype=np.int8),
            chain=tuple(frame["chain"]),
            leader=_agent_or_none(frame.get("leader")),
            target=_agent_or_none(frame.get("target")),
        )
        return self._watch.see(state)


def _agent_or_none(value: Any) -> int:
    return int(value) if isinstance(value, int) else NO_AGENT


@dataclass
class GameRecord:
    """One game as seen so far (after its header)."""

    game: str
    header: Frame
    latest: Frame | None = None
    catches: list[dict[str, Any]] = field(default_factory=list)
    rejected: list[dict[str, Any]] = field(default_factory=list)
    missed: dict[int, int] = field(default_factory=dict)
    dropped: int = 0  # events the coordinator's history had no room for (feed_history.py)
    result: Frame | None = None
    trap_since: int | None = None
    trap: FrameTrapWatch | None = None
    behind: list[Frame] = field(default_factory=list)  # steps in a row behind the latest
    camera: dict[str, Frame] = field(default_factory=dict)  # the latest poses and image

    @property
    def step(self) -> int:
        return int(self.latest["step"]) if self.latest else 0

    @property
    def over(self) -> bool:
        return self.result is not None

    def apply(self, frame: Frame) -> Frame:
        """Take the next frame of this game: the frame as taken (a step may carry the events
        of steps it brought back, see `_behind`); ProtocolError if it does not follow.

        Nothing one frame says can stop the record from following the game (on a router
        without access rules anyone may publish on the feed): a step that goes on after a
        result shows that result was not the game's end, and the result is dropped; steps
        that keep coming behind the latest one (after a forged step far ahead) are taken
        once `RESYNC` of them follow each other.
        """
        kind = frame_type(frame)
        if kind == "header":
            raise ProtocolError(f"game {self.game!r}: a second header (start a new record)")
        if kind in CAMERA_TYPES:
            check_camera(frame)
            self.camera[kind] = frame
            return frame
        if kind == "result":
            check_result(frame, self.header)
            self.result = frame
            return frame
        check_step(frame, self.header)
        if frame["step"] <= self.step:
            return self._behind_latest(frame)
        self.behind = []
        self.result = None  # the game went on: that result was not its end
        self._take(frame)
        return frame

    def _behind_latest(self, frame: Frame) -> Frame:
        if self.behind and frame["step"] <= self.behind[-1]["step"]:
            self.behind = []
        self.behind.append(frame)
        if len(self.behind) < RESYNC:
            raise ProtocolError(
                f"game {self.game!r}: step {frame['step']} after step {self.step}; "
                "steps must increase"
            )
        taken, self.behind = self.behind, []
        self.result = None
        for step in taken:
            self._take(step)
        merged = taken[0]
        for step in taken[1:]:
            merged = merge_steps(merged, step)
        return merged

    def _take(self, frame: Frame) -> None:
        self.latest = frame
        if self.trap is not None:
            self.trap_since = self.trap.see(frame)
        self.catches.extend(frame["catches"])
        self.rejected.extend(frame["rejected"])
        for agent in frame["missed"]:
            self.missed[agent] = self.missed.get(agent, 0) + 1
        self.dropped += frame.get("dropped") or 0

    def catch_up(self) -> list[Frame]:
        """The frames that bring a new viewer to the present: header, one step, result."""
        frames: list[Frame] = [self.header]
        if self.latest is not None:
            summary = dict(self.latest)
            summary["catches"] = list(self.catches)
            summary["rejected"] = list(self.rejected)
            summary["missed"] = [a for a, n in sorted(self.missed.items()) for _ in range(n)]
            summary["skipped"] = max(self.step - 1, 0)
            if self.dropped:
                summary["dropped"] = self.dropped
            frames.append(self.annotated(summary))
        if self.result is not None:
            frames.append(self.result)
        frames.extend(self.camera.values())
        return frames

    def annotated(self, step: Frame) -> Frame:
        """The step frame as viewers get it: with "trap" (the loop's first cycle) once trapped."""
        return step if self.trap_since is None else {**step, "trap": self.trap_since}

    def summary(self) -> dict[str, Any]:
        """A line of the game list: id, cycle, agents, strategies, over."""
        params = self.header.get("params", {})
        return {
            "game": self.game,
            "step": self.step,
            "agents": len(self.header["agents"]),
            "escapee": params.get("escapee"),
            "chain": params.get("chain"),
            "over": self.over,
            "trap": self.trap_since,
        }


def start_record(frame: Frame) -> GameRecord:
    """A new record from a header frame (checked)."""
    if frame_type(frame) != "header":
        raise ProtocolError(f"game {game_of(frame)!r}: a {frame['type']} frame before the header")
    check_header(frame)
    return GameRecord(game=game_of(frame), header=frame, trap=FrameTrapWatch(frame))
