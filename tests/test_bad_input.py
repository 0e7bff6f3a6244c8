"""Issue 12: every bad input a careless or hostile user gave, through the real command line.

Each case runs `python -m chaincatch ...` and must end with exit code 2 and ONE line on
stderr that names the option (or the file and line) — never a traceback. None of them may
open a Zenoh session: a `sitecustomize` on the path makes `zenoh.open` exit with 99, so a
case that would have started a game (and waited for robots) fails loudly instead.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest
from process_cases import run_cli

pytestmark = pytest.mark.process  # every test here starts the command as a process

OK_SCENARIO = """\
[arena]
width = 12
height = 12

[[agents]]
x = 3
y = 3
role = "catcher"

[[agents]]
x = 6
y = 6
"""
ROBOTS = """\
[robots.a]
driver = "grid"
address16 = "0001"
"""
DEPLOYMENT = """\
[game]
id = "lab"

[coordinator]
host = "base"

[[robots]]
name = "a"
host = "base"

[[robots]]
name = "b"
host = "base"
"""
GUARD = """\
import os, sys
import zenoh
def _no_session(*args, **kwargs):
    sys.stderr.write("test_bad_input: a Zenoh session was opened\\n")
    os._exit(99)
zenoh.open = _no_session
"""


def scenario(replace: tuple[str, str] | None = None, prefix: str = "") -> str:
    text = OK_SCENARIO if replace is None else OK_SCENARIO.replace(*replace, 1)
    return prefix + text


# file name -> content (bytes or text), written once into the cases' folder
FILES: dict[str, str | bytes] = {
    "arena5.toml": "arena = 5\n" + OK_SCENARIO.split("[arena]\nwidth = 12\nheight = 12\n")[1],
    "params-abc.toml": scenario(prefix='params = "abc"\n'),
    "not-utf8.toml": b"[arena]\nwidth = 12 # \xff\xfe\n",
    "x-5.9.toml": scenario(("x = 3", "x = 5.9")),
    "x-true.toml": scenario(("x = 3", "x = true")),
    "x-7.toml": scenario(("x = 3", 'x = "7"')),
    "widht.toml": scenario(("width", "widht")),
    "rol.toml": scenario(('role = "catcher"', 'rol = "catcher"')),
    "robot-a-b.toml": scenario(('role = "catcher"', 'role = "catcher"\nname = "a/b*"')),
    "k-nan.toml": scenario(prefix="[params]\nk = nan\n"),
    "nsd-inf.toml": scenario(prefix="[params]\nnsd = inf\n"),
    "seed-minus.toml": scenario(prefix="[params]\nseed = -1\n"),
    "agents-param.toml": scenario(prefix="[params]\nagents = 3\n"),
    "huge-arena.toml": scenario(("width = 12\nheight = 12", "width = 100000\nheight = 100000")),
    "syntax.toml": scenario(("x = 3", "x = = 3")),
    "robots-ok.toml": ROBOTS,
    "robots-list.toml": "robots = [1, 2]\n",
    "robots-not-utf8.toml": ROBOTS.encode() + b"# \xff\n",
    "robots-ffff.toml": ROBOTS.replace('"0001"', '"FFFF"'),
    "robots-ffff64.toml": ROBOTS.replace('address16 = "0001"', 'address64 = "000000000000FFFF"'),
    "robots-heading.toml": ROBOTS + "heading = 2.5\n",
    "robots-speed-nan.toml": ROBOTS + "[robots.a.calibration]\nspeed_cm_s = nan\n",
    "robots-name.toml": ROBOTS.replace("[robots.a]", '[robots."a/b*"]'),
    "deploy-ok.toml": DEPLOYMENT + '[router]\nhost = "base"\nlisten = ["tcp/127.0.0.1:0"]\n',
    "launch-robots-x.toml": 'robots = "x"\n' + DEPLOYMENT.split("[[robots]]")[0],
    "launch-hosts-h3.toml": DEPLOYMENT + "[hosts]\nh = 3\n",
    "launch-seed-7.toml": DEPLOYMENT.replace('id = "lab"', 'id = "lab"\nseed = "7"'),
    "launch-deadline-0.toml": DEPLOYMENT.replace(
        'host = "base"\n', 'host = "base"\ndeadline = 0\n', 1
    ),
    "launch-game-id.toml": DEPLOYMENT.replace('id = "lab"', 'id = "a/b"'),
    "launch-not-utf8.toml": b"[game]\nid = '\xff'\n",
    "deep.jsonl": "[" * 100_000 + "]" * 100_000 + "\n",
    "big-int.jsonl": '{"type": "header", "seed": ' + "1" * 5000 + "}\n",
    "old-trace.jsonl": '{"type": "header"}\n',
    "old.mcap": b"mine",
    "a-file": "a file, not a folder\n",
}

# (id, argv with {d} for the cases' folder, what the one line must contain)
CASES: list[tuple[str, list[str], str]] = [
    # the first list: tracebacks before
    (
        "scenario arena = 5",
        ["simulate", "--scenario", "{d}/arena5.toml"],
        "arena5.toml:1: arena = 5",
    ),
    (
        "scenario params = 'abc'",
        ["simulate", "--scenario", "{d}/params-abc.toml"],
        "params-abc.toml:1: params",
    ),
    (
        "scenario not UTF-8",
        ["simulate", "--scenario", "{d}/not-utf8.toml"],
        "not-utf8.toml:2: the scenario file is not UTF-8",
    ),
    (
        "robots = [1, 2]",
        ["gateway", "--robots", "{d}/robots-list.toml", "--port", "/dev/null"],
        "robots-list.toml:1: robots = [1, 2]",
    ),
    (
        "robots file not UTF-8",
        ["emulate-radio", "--robots", "{d}/robots-not-utf8.toml", "--tcp", "0"],
        "robots-not-utf8.toml:4: the robot file is not UTF-8",
    ),
    (
        "launch robots = 'x'",
        ["launch", "{d}/launch-robots-x.toml", "--host", "base"],
        "launch-robots-x.toml:1: robots = 'x'",
    ),
    (
        "launch [hosts] h = 3",
        ["launch", "{d}/launch-hosts-h3.toml", "--host", "base"],
        "launch-hosts-h3.toml:15: hosts.h = 3",
    ),
    ("simulate --seed -1", ["simulate", "--seed", "-1"], "argument --seed: -1 is out of range"),
    ("play --seed 10^23", ["play", "--seed", "99999999999999999999999"], "argument --seed:"),
    (
        "coordinator --join-timeout nan",
        ["coordinator", "--join-timeout", "nan"],
        "argument --join-timeout: nan is not allowed",
    ),
    (
        "experiment --out FILE",
        ["experiment", "--out", "{d}/a-file", "--agents", "3", "--experiments", "1"],
        "--out {d}/a-file: is a file, not a directory",
    ),
    (
        "secure --out FILE",
        ["secure", "{d}/deploy-ok.toml", "--out", "{d}/a-file"],
        "--out {d}/a-file: is a file, not a directory",
    ),
    (
        "replay nested 100000 deep",
        ["replay", "{d}/deep.jsonl", "--terminal"],
        "deep.jsonl line 1: not JSON (nested too deeply",
    ),
    (
        "play robot named a/b*",
        ["play", "--scenario", "{d}/robot-a-b.toml"],
        "robot-a-b.toml:9: agents[0].name = 'a/b*': not usable in a Zenoh key",
    ),
    # the second list: accepted in silence before
    ("simulate --k nan", ["simulate", "--k", "nan"], "argument --k: nan is not allowed"),
    ("simulate --nsd inf", ["simulate", "--nsd", "inf"], "argument --nsd: inf is not allowed"),
    ("simulate --r-safe nan", ["simulate", "--r-safe", "nan"], "argument --r-safe:"),
    # found by an attack on the compiled core: lengths too large for int64 and float64
    # (the compiled core aborted with a corrupted heap, the reference raised OverflowError)
    ("simulate --nsd 1e19", ["simulate", "--nsd", "1e19"], "--nsd 1e+19: give at most 1000000"),
    ("simulate --nsd 1e300", ["simulate", "--nsd", "1e300"], "--nsd 1e+300: give at most"),
    ("simulate --ends-apart 1e300", ["simulate", "--ends-apart", "1e300"], "--ends-apart 1e+300"),
    ("simulate --link-slack 1e300", ["simulate", "--link-slack", "1e300"], "--link-slack 1e+300"),
    (
        "simulate --diameter 10^20",
        ["simulate", "--diameter", "100000000000000000000"],
        "--diameter 100000000000000000000: give a whole number of cells from 1 to 250000",
    ),
    (
        "simulate --slope-leg 10^20",
        ["simulate", "--slope-leg", "100000000000000000000"],
        "--slope-leg 100000000000000000000: give a whole number of cells",
    ),
    (
        "simulate --diameter 250001",
        ["simulate", "--diameter", "250001"],
        "--diameter 250001: give a whole number of cells from 1 to 250000",
    ),
    ("simulate --dtheta=-inf", ["simulate", "--dtheta=-inf"], "argument --dtheta:"),
    ("play --rate inf", ["play", "--rate", "inf"], "argument --rate:"),
    (
        "scenario k = nan",
        ["simulate", "--scenario", "{d}/k-nan.toml"],
        "k-nan.toml:2: params.k = nan: give a finite number",
    ),
    (
        "scenario nsd = inf",
        ["play", "--scenario", "{d}/nsd-inf.toml"],
        "nsd-inf.toml:2: params.nsd = inf",
    ),
    (
        "play --deadline 0",
        ["play", "--deadline", "0"],
        "argument --deadline: 0 is not allowed: give a finite number > 0",
    ),
    ("play --deadline -1", ["play", "--deadline", "-1"], "argument --deadline: -1 is not allowed"),
    ("coordinator --deadline 0", ["coordinator", "--deadline", "0"], "argument --deadline:"),
    (
        "scenario x = 5.9",
        ["simulate", "--scenario", "{d}/x-5.9.toml"],
        "x-5.9.toml:6: agents[0].x = 5.9: give an integer",
    ),
    (
        "scenario x = true",
        ["simulate", "--scenario", "{d}/x-true.toml"],
        "x-true.toml:6: agents[0].x = true",
    ),
    (
        "scenario x = '7'",
        ["simulate", "--scenario", "{d}/x-7.toml"],
        "x-7.toml:6: agents[0].x = '7'",
    ),
    (
        "scenario widht",
        ["simulate", "--scenario", "{d}/widht.toml"],
        "widht.toml:2: arena.widht: unknown key; known: height, width",
    ),
    (
        "scenario rol",
        ["simulate", "--scenario", "{d}/rol.toml"],
        "rol.toml:8: agents[0].rol: unknown key",
    ),
    (
        "robots FFFF",
        ["gateway", "--robots", "{d}/robots-ffff.toml", "--port", "/dev/null"],
        "robots-ffff.toml:3: robots.a.address16 = 'FFFF': the broadcast address",
    ),
    (
        "robots 64-bit broadcast",
        ["emulate-radio", "--robots", "{d}/robots-ffff64.toml"],
        "robots-ffff64.toml:3: robots.a.address64",
    ),
    # the arena bound
    (
        "simulate 100000 x 100000",
        ["simulate", "--width", "100000", "--height", "100000", "--agents", "10"],
        "a 100000 x 100000 arena needs 260.8 GiB for simulate",
    ),
    (
        "play 10000 x 10000",
        ["play", "--width", "10000", "--height", "10000"],
        "more than --max-memory 4.0 GiB",
    ),
    (
        "coordinator 20000 x 20000",
        ["coordinator", "--width", "20000", "--height", "20000"],
        "for the coordinator",
    ),
    (
        "scenario 100000 x 100000",
        ["play", "--scenario", "{d}/huge-arena.toml"],
        "a 100000 x 100000 arena needs",
    ),
    (
        "simulate --max-memory 12000^2",
        ["simulate", "--width", "12000", "--height", "12000", "--max-memory", "2GiB"],
        "more than --max-memory 2.0 GiB",
    ),
    (
        "--max-memory 2parsec",
        ["simulate", "--max-memory", "2parsec"],
        "argument --max-memory: '2parsec' is not a size",
    ),
    # nothing lost: an existing file is refused before the game starts
    (
        "simulate --trace existing",
        ["simulate", "--trace", "{d}/old-trace.jsonl"],
        "--trace {d}/old-trace.jsonl: the file exists; give --force",
    ),
    (
        "play --trace existing",
        ["play", "--trace", "{d}/old-trace.jsonl"],
        "--trace {d}/old-trace.jsonl: the file exists",
    ),
    (
        "coordinator --trace existing",
        ["coordinator", "--trace", "{d}/old-trace.jsonl", "--agents", "2"],
        "--trace {d}/old-trace.jsonl: the file exists",
    ),
    (
        "coordinator --mcap existing",
        ["coordinator", "--mcap", "{d}/old.mcap"],
        "--mcap {d}/old.mcap: the file exists",
    ),
    ("simulate --trace FOLDER", ["simulate", "--trace", "{d}", "--force"], "is a directory"),
    (
        "simulate --trace missing folder",
        ["simulate", "--trace", "{d}/no/t.jsonl"],
        "no folder {d}/no",
    ),
    (
        "export --mcap existing",
        ["export", "{d}/old-trace.jsonl", "--mcap", "{d}/old.mcap"],
        "--mcap {d}/old.mcap: the file exists",
    ),
    # more, found by trying
    (
        "simulate --trace /dev/full",
        ["simulate", "--trace", "/dev/full", "--force"],
        "cannot write the trace /dev/full: No space left on device",
    ),
    (
        "play --agent-logs FILE",
        ["play", "--agent-logs", "{d}/a-file"],
        "--agent-logs {d}/a-file: is a file, not a directory",
    ),
    (
        "scenario syntax error",
        ["simulate", "--scenario", "{d}/syntax.toml"],
        "syntax.toml:6: the scenario file is not valid TOML",
    ),
    (
        "scenario seed = -1",
        ["simulate", "--scenario", "{d}/seed-minus.toml"],
        "seed-minus.toml:2: params.seed = -1: give an integer from 0 to",
    ),
    (
        "scenario [params] agents",
        ["simulate", "--scenario", "{d}/agents-param.toml"],
        "agents-param.toml:2: params.agents",
    ),
    (
        "scenario missing",
        ["simulate", "--scenario", "{d}/none.toml"],
        "none.toml: the scenario file does not exist",
    ),
    ("scenario a folder", ["simulate", "--scenario", "{d}"], "is a directory, not a scenario file"),
    (
        "replay 5000-digit integer",
        ["replay", "{d}/big-int.jsonl", "--terminal"],
        "big-int.jsonl line 1: not JSON",
    ),
    (
        "replay --port 70000",
        ["replay", "{d}/deep.jsonl", "--port", "70000"],
        "argument --port: 70000 is out of range: give a port",
    ),
    (
        "simulate --agents 5.9",
        ["simulate", "--agents", "5.9"],
        "argument --agents: '5.9' is not an integer",
    ),
    (
        "simulate --seed 1e3",
        ["simulate", "--seed", "1e3"],
        "argument --seed: '1e3' is not an integer",
    ),
    (
        "simulate --max-steps 10^10",
        ["simulate", "--max-steps", "10000000000"],
        "argument --max-steps:",
    ),
    (
        "coordinator --game a/b",
        ["coordinator", "--game", "a/b"],
        "argument --game: game id 'a/b' is not usable in a Zenoh key",
    ),
    (
        "coordinator --robots a,a",
        ["coordinator", "--robots", "a,a"],
        "argument --robots: 'a,a' names a robot twice",
    ),
    (
        "coordinator --robots x*",
        ["coordinator", "--robots", "a,x*"],
        "argument --robots: robot name 'x*'",
    ),
    (
        "coordinator --absent-limit inf",
        ["coordinator", "--absent-limit", "inf"],
        "argument --absent-limit:",
    ),
    ("agent --robot a#b", ["agent", "--robot", "a#b"], "argument --robot: robot name 'a#b'"),
    (
        "agent --join-timeout -5",
        ["agent", "--robot", "a", "--join-timeout", "-5"],
        "argument --join-timeout:",
    ),
    (
        "agent --coordinator-grace nan",
        ["agent", "--robot", "a", "--coordinator-grace", "nan"],
        "argument --coordinator-grace:",
    ),
    (
        "gateway --drain nan",
        ["gateway", "--robots", "x", "--port", "y", "--drain", "nan"],
        "argument --drain:",
    ),
    (
        "emulate-radio --reboot a@nan",
        ["emulate-radio", "--robots", "{d}/robots-ok.toml", "--reboot", "a@nan"],
        "--reboot 'a@nan': write NAME@SECONDS, seconds a finite number",
    ),
    (
        "emulate-radio --hang without --firmware",
        ["emulate-radio", "--robots", "{d}/robots-ok.toml", "--hang", "a@1"],
        "--hang: only a robot running its firmware hangs: add --firmware",
    ),
    (
        "emulate-radio --loss nan",
        ["emulate-radio", "--robots", "x", "--loss", "nan"],
        "argument --loss: nan is not a probability",
    ),
    (
        "robots heading = 2.5",
        ["emulate-radio", "--robots", "{d}/robots-heading.toml"],
        "robots-heading.toml:4: robots.a.heading = 2.5: give an integer from 0 to 7",
    ),
    (
        "robots speed = nan",
        ["emulate-radio", "--robots", "{d}/robots-speed-nan.toml"],
        "robots-speed-nan.toml:5: robots.a.calibration.speed_cm_s = nan",
    ),
    (
        "robots named a/b*",
        ["emulate-radio", "--robots", "{d}/robots-name.toml"],
        "robots-name.toml:1: robots.a/b*",
    ),
    (
        "launch seed = '7'",
        ["launch", "{d}/launch-seed-7.toml", "--host", "base"],
        "launch-seed-7.toml:3: game.seed = '7': give an integer",
    ),
    (
        "launch deadline = 0",
        ["launch", "{d}/launch-deadline-0.toml", "--host", "base"],
        "launch-deadline-0.toml:6: coordinator.deadline = 0",
    ),
    (
        "launch game id a/b",
        ["launch", "{d}/launch-game-id.toml", "--host", "base"],
        "launch-game-id.toml:2: game.id = 'a/b'",
    ),
    (
        "launch not UTF-8",
        ["launch", "{d}/launch-not-utf8.toml"],
        "launch-not-utf8.toml:2: the deployment file is not UTF-8",
    ),
    ("experiment --seed -1", ["experiment", "--seed", "-1"], "argument --seed:"),
    ("experiment --experiments 0", ["experiment", "--experiments", "0"], "argument --experiments:"),
    (
        "check-strategy --cycles 0",
        ["check-strategy", "naive", "--cycles", "0"],
        "argument --cycles:",
    ),
]


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("bad-input")
    for name, content in FILES.items():
        path = d / name
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content, encoding="utf-8")
    guard = d / "guard"
    guard.mkdir()
    (guard / "sitecustomize.py").write_text(GUARD)
    return d


def run_case(argv: list[str], folder: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(folder / "guard")}
    return run_cli(
        *(a.format(d=folder) for a in argv), timeout=120, env=env, stdin=subprocess.DEVNULL
    )


@pytest.mark.parametrize(("argv", "needle"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_and_exit_2(folder: Path, argv: list[str], needle: str) -> None:
    run = run_case(argv, folder)
    assert run.returncode == 2, run.stderr[-2000:]
    assert "Traceback" not in run.stderr
    assert run.stderr.count("\n") == 1, run.stderr
    assert run.stderr.startswith(f"chaincatch {argv[0]}: error: "), run.stderr
    assert needle.format(d=folder) in run.stderr
    assert run.stdout == ""


def test_the_refused_files_are_as_they_were(folder: Path) -> None:
    """After every case: the trace and MCAP file that the cases would have replaced."""
    for argv in (["simulate", "--trace", "{d}/old-trace.jsonl"], ["export", "{d}/old-trace.jsonl",
                 "--mcap", "{d}/old.mcap"]):  # fmt: skip
        assert run_case(argv, folder).returncode == 2
    assert (folder / "old-trace.jsonl").read_text() == FILES["old-trace.jsonl"]
    assert (folder / "old.mcap").read_bytes() == FILES["old.mcap"]


def test_force_replaces_the_trace(folder: Path, tmp_path: Path) -> None:
    trace = tmp_path / "t.jsonl"
    trace.write_text("old\n")
    run = run_case(["simulate", "--agents", "3", "--max-steps", "5", "--trace", str(trace),
                    "--force"], folder)  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert trace.read_text().startswith('{"type":"header"')


def test_the_guard_catches_a_session(folder: Path) -> None:
    """The guard works: a case that opens a Zenoh session exits with 99, not 2."""
    run = run_case(["router", "--listen", "tcp/127.0.0.1:0"], folder)
    assert run.returncode == 99 and "a Zenoh session was opened" in run.stderr


def test_a_trace_of_a_huge_arena_replays_in_the_terminal(folder: Path, tmp_path: Path) -> None:
    """A trace whose header says 10^9 x 10^9 cells: the terminal view draws it at the
    terminal's size (its walls were drawn cell by cell: it never ended)."""
    trace = tmp_path / "t.jsonl"
    made = run_case(
        ["simulate", "--agents", "3", "--max-steps", "3", "--trace", str(trace)], folder
    )
    assert made.returncode == 0, made.stderr
    lines = [json.loads(line) for line in trace.read_text().splitlines()]
    lines[0].update(width=10**9, height=10**9)
    trace.write_text("".join(json.dumps(line) + "\n" for line in lines))
    run = run_case(["replay", str(trace), "--terminal", "--speed", "0"], folder)
    assert run.returncode == 0, run.stderr
    assert "#" in run.stdout
