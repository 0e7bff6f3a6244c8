"""What the monitor knows of one game: its header, its latest cycle and its whole timeline.

A `GameRecord` takes the frames of one game in order and keeps what a viewer that joins
late needs: the header, the latest step frame, every catch and rejected catch so far, the
missed moves per agent and the result. `catch_up()` turns that into the frames a new
viewer is sent, so that the page and the terminal view build their timeline the same way
whether they watched from the start or not. Pure: no clock, no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from chaincatch.monitor.frames import (
    Frame,
    check_header,
    check_result,
    check_step,
    frame_type,
    game_of,
)

from chaincatch.errors import ProtocolError


@dataclass
class GameRecord:
    """One game as seen so far (after its header)."""

    game: str
    header: Frame
    latest: Frame | None = None
    catches: list[dict[str, Any]] = field(default_factory=list)
    rejected: list[dict[str, Any]] = field(default_factory=list)
    missed: dict[int, int] = field(default_factory=dict)
    result: Frame | None = None

    @property
    def step(self) -> int:
        return int(self.latest["step"]) if self.latest else 0

    @property
    def over(self) -> bool:
        return self.result is not None

    def apply(self, frame: Frame) -> None:
        """Take the next frame of this game; ProtocolError if it does not follow."""
        kind = frame_type(frame)
        if kind == "header":
            raise ProtocolError(f"game {self.game!r}: a second header (start a new record)")
        if self.result is not None:
            raise ProtocolError(f"game {self.game!r}: a {kind} frame after the result")
        if kind == "result":
            check_result(frame)
            self.result = frame
            return
        check_step(frame, self.header)
        if frame["step"] <= self.step:
            raise ProtocolError(
                f"game {self.game!r}: step {frame['step']} after step {self.step}; "
                "steps must increase"
            )
        self.latest = frame
        self.catches.extend(frame["catches"])
        self.rejected.extend(frame["rejected"])
        for agent in frame["missed"]:
            self.missed[agent] = self.missed.get(agent, 0) + 1

    def catch_up(self) -> list[Frame]:
        """The frames that bring a new viewer to the present: header, one step, result."""
        frames: list[Frame] = [self.header]
        if self.latest is not None:
            summary = dict(self.latest)
            summary["catches"] = list(self.catches)
            summary["rejected"] = list(self.rejected)
            summary["missed"] = [a for a, n in sorted(self.missed.items()) for _ in range(n)]
            summary["skipped"] = max(self.step - 1, 0)
            frames.append(summary)
        if self.result is not None:
            frames.append(self.result)
        return frames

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
        }


def start_record(frame: Frame) -> GameRecord:
    """A new record from a header frame (checked)."""
    if frame_type(frame) != "header":
        raise ProtocolError(f"game {game_of(frame)!r}: a {frame['type']} frame before the header")
    check_header(frame)
    return GameRecord(game=game_of(frame), header=frame)
