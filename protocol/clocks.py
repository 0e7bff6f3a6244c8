"""Another process's clock set against ours, from the times it stamps its messages with.

The gateway sets the camera's clock against its own (when was this frame taken?), and the
synthetic camera sets the emulated radio's (when were these true poses taken?): both learn
the difference from the stamps of the messages they hear, the same way (`ClockMatch`).
"""

from __future__ import annotations

from dataclasses import dataclass

# how fast another process's clock may drift from ours: 0.1 %, more than two machines'
# clocks do, far less than a loaded machine delays a message
CLOCK_DRIFT = 1e-3


@dataclass
class ClockMatch:
    """Another process's clock set against ours from the times it stamps its messages with
    (a camera's frames, the emulated radio's true poses), for the time each was taken.

    No message comes before it is taken, so the smallest difference yet between when one
    came and its stamp is the nearest to the clocks' own difference: a message that comes
    late, as on a loaded machine, is known for the old one it is. That difference may creep
    up by `CLOCK_DRIFT` of the time since (two machines' clocks drift apart); a clock that
    goes back has started again, and is learnt afresh."""

    offset: float | None = None  # our clock less theirs
    offset_at: float = 0.0
    last: float = 0.0

    def heard(self, stamped: float, now: float) -> float:
        """A message stamped `stamped` (their clock) came at `now` (ours): when it was taken,
        on our clock (at the latest)."""
        if self.offset is None or stamped < self.last:
            self.offset = now - stamped
        crept = self.offset + CLOCK_DRIFT * max(0.0, now - self.offset_at)
        self.offset, self.offset_at, self.last = min(crept, now - stamped), now, stamped
        return stamped + self.offset

    def ours(self, stamped: float) -> float | None:
        """Their time `stamped` on our clock (at the latest); None before any message."""
        return None if self.offset is None else stamped + self.offset
