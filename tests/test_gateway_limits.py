"""At the most robots a gateway takes (gateway/config.py MAX_ROBOTS), its reports still fit.

Each cycle the gateway reports every robot's result (`MovesReport`) and, now and then,
every robot's link counters (`HealthReport`); the coordinator refuses a message above
`MAX_MESSAGE` on decode, and the monitor frames that carry the counters must stay within
half of the Zenoh payload limit. Built here at their longest: 64-character names, a
failure reason of a thousand 4-byte characters (the gateway keeps `MAX_REASON` of them),
every counter at a huge value.
"""

from __future__ import annotations

import msgpack

from chaincatch.gateway.bridge import link_counters
from chaincatch.gateway.config import MAX_ROBOTS
from chaincatch.gateway.follow import CycleBook
from chaincatch.gateway.link import LinkHealth, MoveFailed
from chaincatch.protocol import messages as m
from chaincatch.protocol.zconfig import MAX_PAYLOAD

NAMES = [f"{'r' * 58}{i:06d}" for i in range(MAX_ROBOTS)]  # 64 characters, the longest
GAME = "g" * 64
HUGE = 1 << 62


def test_a_report_of_every_robot_failing_at_length_fits_and_reads_back() -> None:
    book = CycleBook(GAME)
    book.expect(m.MAX_STEP - 1, NAMES)
    reports = [book.note(MoveFailed(name, m.MAX_STEP - 1, "\U0001d11e" * 1000)) for name in NAMES]
    report = reports[-1]
    assert report is not None and all(r is None for r in reports[:-1])
    raw = m.encode(report)
    assert len(raw) <= m.MAX_MESSAGE, len(raw)
    back = m.decode(m.MovesReport, raw, GAME)
    assert back == report and len(back.failed) == MAX_ROBOTS
    assert all(len(reason) == m.MAX_REASON for _, reason in back.failed)


def link_health() -> dict[str, dict[str, object]]:
    """Every robot's counters as the gateway sends them (gateway/bridge.py health_report)."""
    counters = link_counters(LinkHealth("x", *(HUGE,) * 8, "s" * 64, True, HUGE))
    return {name: dict(counters) for name in NAMES}


def test_every_robots_link_counters_fit_a_health_report_and_a_monitor_frame() -> None:
    report = m.HealthReport(GAME, m.MAX_STEP - 1, True, link_health(), HUGE, HUGE, HUGE)
    raw = m.encode(report)
    assert len(raw) <= m.MAX_MESSAGE, len(raw)
    assert m.decode(m.HealthReport, raw, GAME) == report
    far = m.MAX_COORD - 1
    step = {  # the coordinator's monitor step frame of such a game, with the counters
        "type": "step", "v": m.VERSION, "game": GAME, "step": m.MAX_STEP - 1,
        "positions": [[far, far]] * MAX_ROBOTS, "roles": ["escapee"] * MAX_ROBOTS,
        "chain": list(range(MAX_ROBOTS)), "catches": [[i, i] for i in range(MAX_ROBOTS)],
        "rejected": [], "missed": list(range(MAX_ROBOTS)),
        "presence": dict.fromkeys(NAMES, "missing"), "decision_ms": dict.fromkeys(NAMES, 1.5),
        "link_health": report.robots,
    }  # fmt: skip
    assert 2 * len(msgpack.packb(step, use_bin_type=True)) <= MAX_PAYLOAD
