"""The firmware speaks the grid protocol v1 exactly as docs/robots.md and `GridRobot` do.

docs/robots.md's byte examples, byte for byte, through the firmware in simavr; then
Hypothesis byte streams (valid messages, repeated seqs, bad check bytes, garbage, messages
cut anywhere) fed both to the firmware and to the reference model (`GridStreamDecoder` +
`GridRobot`): the replies must be the same bytes. The protocol code compiled for the host
takes many streams in a second; the firmware in simavr (one long-lived simulator for the
module, reset between examples) takes fewer, since its moves take simulated time.
"""

from __future__ import annotations

import re
import struct
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest
from firmware_cases import (
    FIRMWARE,
    Build,
    HostGrid,
    Model,
    built_firmware,
    message,
    read_exactly,
)
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from process_cases import wait_for

from chaincatch.gateway.drivers import GridDone, GridStarted, encode_grid
from chaincatch.gateway.simavr_robot import Body, SimulatedRobot

pytestmark = pytest.mark.process  # the firmware runs in simavr or as a host build: a process

DOCS = Path(__file__).resolve().parent.parent / "docs" / "robots.md"


@pytest.fixture(scope="module")
def build() -> Build:
    return built_firmware()


@pytest.fixture(scope="module")
def robot(build: Build) -> Iterator[SimulatedRobot]:
    """One simulator for the differential test's examples (only that test uses it: the
    robot's id outlives a reset, and the model must have followed every byte)."""
    sim = fresh(build)
    assert read_exactly(sim, 4, 5.0) == bytes.fromhex("C183FF7D")  # its power-on HELLO
    yield sim
    assert sim.close() == 0, sim.errors


def doc_examples() -> dict[str, bytes]:
    """docs/robots.md's examples: `START(...)` is `C1 01 ...`, by the message's name."""
    text = DOCS.read_text(encoding="utf-8")
    line = text[text.index("Examples: ") :].split("\n\n")[0]
    found = re.findall(
        r"(START|MOVE|DONE|RESUME)\b(?:\([^)]*\))?`?[^`;]*?\s+is\s+`([0-9A-F ]+)`", line
    )
    return {name: bytes.fromhex(hexes) for name, hexes in found}


def talk(robot: SimulatedRobot, data: bytes, expected: bytes, timeout_s: float = 10.0) -> bytes:
    robot.write(data)
    return read_exactly(robot, len(expected), timeout_s)


def boot(robot: SimulatedRobot, model: Model) -> None:
    """Reset the MCU: its first bytes must be the HELLO the model says on boot, and nothing
    before it (so no reply of the last example came late or twice)."""
    hello = model.boot()
    robot.reset()
    assert read_exactly(robot, len(hello), 5.0) == hello


def test_build_fits_the_chip_and_prints_its_size(build: Build) -> None:
    flash = int(re.search(r"Program:\s+(\d+) bytes", build.make_output).group(1))  # type: ignore[union-attr]
    ram = int(re.search(r"Data:\s+(\d+) bytes", build.make_output).group(1))  # type: ignore[union-attr]
    assert 0 < flash < 32 * 1024 and 0 < ram < 2 * 1024, build.make_output
    assert "-Wall -Wextra -Werror" in (FIRMWARE / "Makefile").read_text(encoding="utf-8")


def eeprom_image(hex_file: Path) -> bytes:
    """The bytes of an Intel HEX file's data records."""
    data = b""
    for line in hex_file.read_text(encoding="ascii").split():
        record = bytes.fromhex(line[1:])
        if record[3] == 0:
            data += record[4 : 4 + record[0]]
    return data


def test_make_eeprom_with_a_calibration_rebuilds_an_earlier_build(
    build: Build, tmp_path: Path
) -> None:
    """docs/robots.md's `make eeprom CELL_UM=...` after a `make`: the image has the cell
    (after the layout's magic, little-endian), and a plain `make` again the default."""
    del build  # the tools are there
    make = ["make", "-s", "-C", str(FIRMWARE), f"BUILD={tmp_path}"]
    magic = struct.pack("<H", 0x4731)
    for argv, cell in ((["all"], 29333), (["eeprom", "CELL_UM=53000"], 53000), (["all"], 29333)):
        done = subprocess.run([*make, *argv], capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stdout + done.stderr
        assert magic + struct.pack("<H", cell) in eeprom_image(tmp_path / "gridbot.eep"), argv


def fresh(build: Build) -> SimulatedRobot:
    return SimulatedRobot(build.elf, Body(), fast=True, pose_every_ms=0, simulator=build.sim)


def test_docs_examples_byte_for_byte(build: Build) -> None:
    examples = doc_examples()
    assert set(examples) == {"START", "MOVE", "DONE", "RESUME"}
    robot = fresh(build)
    try:
        examples_through(robot, examples)
    finally:
        robot.close()


def examples_through(robot: SimulatedRobot, examples: dict[str, bytes]) -> None:
    assert read_exactly(robot, 4, 5.0) == bytes.fromhex("C183FF7D")  # HELLO, no start yet
    # the doc's START, then its MOVE from (11, 299) so that its DONE is the doc's, at (10, 300)
    start = examples["START"]
    assert talk(robot, start, encode_grid(GridStarted(3, 10, 300))) == encode_grid(
        GridStarted(3, 10, 300)
    )
    moved_from = bytearray(start)
    moved_from[3:7] = bytes.fromhex("000B012B")  # x 11, y 299
    moved_from[-1] = 0xFF - (sum(moved_from[1:-1]) & 0xFF)
    assert talk(robot, bytes(moved_from), b"x" * 8) == encode_grid(GridStarted(3, 11, 299))
    assert talk(robot, examples["MOVE"], examples["DONE"]) == examples["DONE"]
    assert talk(robot, examples["MOVE"], examples["DONE"]) == examples["DONE"]  # again: no move
    resumed = encode_grid(GridStarted(3, 10, 300))  # a started robot keeps its own cell
    assert talk(robot, examples["RESUME"], resumed) == resumed


def test_a_fresh_robot_says_hello_ff_and_a_move_before_start_gets_hello(
    build: Build,
) -> None:
    sim = fresh(build)
    try:
        assert read_exactly(sim, 4, 5.0) == bytes.fromhex("C183FF7D")
        assert talk(sim, message(0x02, bytes.fromhex("03000101FF")), b"x" * 4) == bytes.fromhex(
            "C183FF7D"
        )
    finally:
        sim.close()


# --- byte streams ------------------------------------------------------------------------

IDS = st.sampled_from((3, 7))
SEQS = st.sampled_from((1, 2, 258))  # few: repeated seqs are common
STEP = st.integers(-1, 1)


def _start_body(draw: st.DrawFn) -> bytes:
    return bytes(
        (
            draw(IDS),
            *draw(st.integers(0, 3)).to_bytes(2, "big"),  # cells near 0: clamping at the edge
            *draw(st.sampled_from((0, 1, 300))).to_bytes(2, "big"),
            draw(st.integers(0, 3)),  # role 3: not a role, the message is rejected
            draw(st.integers(0, 8)),  # heading 8: not a heading, rejected
        )
    )


@st.composite
def piece(draw: st.DrawFn, moves: bool = True) -> bytes:
    """One piece of a stream: a message (to the robot or from it), corrupted or not, or
    garbage that may look like a message's start."""
    kinds = ["start", "resume", "to-base", "garbage", "cut"] + ["move"] * (3 if moves else 0)
    kind = draw(st.sampled_from(kinds))
    if kind in ("start", "resume"):
        raw = message(0x01 if kind == "start" else 0x03, _start_body(draw))
    elif kind == "move":
        dx = draw(st.one_of(STEP, st.just(2)))  # 2: more than a cell, rejected
        raw = message(
            0x02, bytes((draw(IDS), *draw(SEQS).to_bytes(2, "big"), dx & 0xFF, draw(STEP) & 0xFF))
        )
    elif kind == "to-base":
        kind_byte = draw(st.sampled_from((0x81, 0x82, 0x83)))
        size = {0x81: 5, 0x82: 7, 0x83: 1}[kind_byte]
        raw = message(kind_byte, draw(st.binary(min_size=size, max_size=size)))
    elif kind == "garbage":
        return draw(
            st.lists(
                st.sampled_from((0xC1, 0x01, 0x02, 0x03, 0x83, 0x00, 0xFF, 0x7D)), max_size=6
            ).map(bytes)
        )
    else:
        raw = message(0x01, _start_body(draw))[: draw(st.integers(1, 9))]
    if draw(st.integers(0, 5)) == 0:  # a corrupted check byte
        raw = raw[:-1] + bytes(((raw[-1] + 1) & 0xFF,))
    return raw


def streams(max_pieces: int, moves: bool = True) -> st.SearchStrategy[bytes]:
    return st.lists(piece(moves), max_size=max_pieces).map(b"".join)


HOST_GRID: dict[str, HostGrid] = {}
MODELS: dict[str, Model] = {}


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(stream=streams(12), cuts=st.lists(st.integers(0, 120), max_size=4))
def test_the_protocol_code_answers_as_the_model(stream: bytes, cuts: list[int]) -> None:
    host = HOST_GRID.setdefault("lib", HostGrid(built_firmware().lib))
    model = MODELS.setdefault("host", Model())  # the id outlives a boot, in both
    assert host.boot() == model.boot()
    fed_host, fed_model = b"", b""
    for a, b in zip([0, *sorted(cuts)], [*sorted(cuts), len(stream)], strict=True):
        fed_host += host.feed(stream[a:b])  # messages split anywhere
        fed_model += model.feed(stream[a:b])
    assert fed_host == fed_model


REPEATED_MOVE = (
    message(0x01, bytes.fromhex("0300050005 0102".replace(" ", "")))
    + message(0x02, bytes.fromhex("0300070101"))
    + message(0x02, bytes.fromhex("0300070101"))  # its DONE was lost: no second move
)


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(stream=streams(8))
@example(stream=REPEATED_MOVE)
def test_the_firmware_in_simavr_answers_as_the_model(robot: SimulatedRobot, stream: bytes) -> None:
    model = MODELS.setdefault("simavr", Model())  # the id outlives a reset, in both
    boot(robot, model)
    expected = model.feed(stream)
    assert talk(robot, stream, expected) == expected
    assert quiet_for(robot, 4.0) == b""  # and nothing more, once any move had time to end


def quiet_for(robot: SimulatedRobot, sim_s: float, wall_s: float = 60.0) -> bytes:
    """What the firmware sends in the next `sim_s` seconds of simulated time (a simulator
    that stalls fails the test after `wall_s` seconds of wall time, not hangs it)."""
    until = robot.ask_stats().sim_s + sim_s
    out = bytearray()

    def passed() -> bool:
        out.extend(robot.read())
        return robot.ask_stats().sim_s >= until

    wait_for(passed, f"{sim_s:g} s of simulated time", wall_s, every=0)
    return bytes(out) + robot.read()


def test_a_flood_during_a_move_overflows_the_ring_buffer_and_the_robot_plays_on(
    build: Build,
) -> None:
    """600 bytes of garbage while the robot makes a half turn (its ring buffer holds 256):
    it finishes the move, drops what did not fit, and answers the next START."""
    sim = fresh(build)
    try:
        assert len(read_exactly(sim, 4, 5.0)) == 4
        sim.write(message(0x01, bytes.fromhex("0500050005 0100".replace(" ", ""))))
        assert read_exactly(sim, 8, 5.0) == encode_grid(GridStarted(5, 5, 5))
        done = encode_grid(GridDone(5, 1, 4, 5))
        sim.write(message(0x02, bytes.fromhex("050001FF00")) + bytes(range(0x10, 0x6A)) * 7)
        assert read_exactly(sim, len(done), 10.0) == done
        sim.write(bytes(12) + message(0x01, bytes.fromhex("0600070008 0200".replace(" ", ""))))
        assert read_exactly(sim, 8, 10.0) == encode_grid(GridStarted(6, 7, 8))
    finally:
        sim.close()
