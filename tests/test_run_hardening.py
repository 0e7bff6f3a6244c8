"""A run never hangs and always stops; a plugin cannot make a result lie.

Real `chaincatch` processes and real plugins written into tmp_path:

- a plugin that ends its process (`sys.exit`, `SystemExit`, `os._exit`), at import or
  while deciding, is exit code 2 and one line naming it, in `simulate`, `simulate --json`
  and `check-strategy` (a CI gate on `check-strategy` must fail on it);
- what a plugin prints (print, or straight to descriptor 1) never reaches a `--json` stdout;
- a plugin that sleeps forever is stopped by `--decision-timeout` in `simulate`,
  `check-strategy` and `experiment`, in one line naming it;
- `experiment` notices a worker that died (SIGKILL, as the out-of-memory killer sends),
  plays its game again, and gives up in one line on a game that kills its worker twice,
  the rows done kept;
- Ctrl-C and SIGTERM, sent over and over while the run stops, end it: exit 130, one line.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest
from process_cases import children_of, one_error_line, run_cli, wait_for

from chaincatch.agent import guard
from chaincatch.deploy.processes import chaincatch_argv
from chaincatch.errors import StrategyError
from chaincatch.experiment.results import load_results

pytestmark = pytest.mark.process  # these tests run the command as a process

PLUGIN = """
import os, signal, sys, time
from pathlib import Path
import numpy as np

HERE = Path(__file__).parent

def calm(c):
    return np.zeros(c.shape)

def os_exit(c):
    os._exit(0)

def sys_exit(c):
    sys.exit(0)

def raises_exit(c):
    raise SystemExit(3)

def exits_in_a_thread(c):
    import threading
    worker = threading.Thread(target=os._exit, args=(0,))
    worker.start()
    worker.join()
    return np.zeros(c.shape)

def swallowing_exit(c):
    try:
        os._exit(0)
    except Exception:
        return np.zeros(c.shape)

def sleeps(c):
    time.sleep(1e6)

def spins(c):
    while True:
        try:
            pass
        except Exception:
            pass

def stubborn(c):
    while True:
        try:
            time.sleep(10)
        except BaseException:
            pass

def loud(c):
    print("printed by the plugin")
    sys.stdout.flush()
    os.write(1, b"written to fd 1 by the plugin\\n")
    return np.zeros(c.shape)

def killed_once(c):
    mark = HERE / "killed-once"
    if not mark.exists():
        mark.touch()
        os.kill(os.getpid(), signal.SIGKILL)
    return np.zeros(c.shape)

def kills_at_5(c):
    if c.state.n == 5:
        os.kill(os.getpid(), signal.SIGKILL)
    return np.zeros(c.shape)

def slow(c):
    time.sleep(0.05)
    return np.zeros(c.shape)
"""

EXITS_AT_IMPORT = "import sys\nsys.exit(0)\n"
PRINTS_AT_IMPORT = "import numpy as np\nprint('printed as it is imported')\ndef f(c):\n    return np.zeros(c.shape)\n"
GAMES = ["--agents", "3:5", "--experiments", "2", "--max-steps", "60", "--quiet"]


@pytest.fixture
def plugin(tmp_path: Path) -> Path:
    path = tmp_path / "plug.py"
    path.write_text(PLUGIN)
    (tmp_path / "exits_at_import.py").write_text(EXITS_AT_IMPORT)
    (tmp_path / "prints_at_import.py").write_text(PRINTS_AT_IMPORT)
    return path


def cli(cwd: Path, *args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return run_cli(*args, timeout=timeout, cwd=cwd)


def experiment(
    plugin: Path, escapee: str, *options: str
) -> tuple[subprocess.CompletedProcess[str], Path]:
    """`chaincatch experiment` of GAMES, escapee `plug.py:ESCAPEE`, in the plugin's folder:
    the run, and the folder of its outputs."""
    out = plugin.parent / "run"
    argv = ["experiment", *GAMES, "--escapees", f"plug.py:{escapee}", *options, "--out", str(out)]
    return cli(plugin.parent, *argv), out


# --- a plugin that ends its process is an error: exit code 2, one line naming it -------------


@pytest.mark.parametrize(
    "command, strategy, said",
    [
        (["simulate", "--escapee"], "plug.py:os_exit", "os._exit(0)"),
        (["simulate", "--json", "--escapee"], "plug.py:sys_exit", "SystemExit(0)"),
        (["simulate", "--json", "--escapee"], "plug.py:swallowing_exit", "os._exit(0)"),
        (["simulate", "--json", "--escapee"], "plug.py:exits_in_a_thread", "a thread of"),
        (["check-strategy"], "plug.py:exits_in_a_thread", "os._exit(0)"),
        (["simulate", "--chain"], "exits_at_import.py:f", "while loading"),
        (["simulate", "--json", "--escapee"], "exits_at_import.py:f", "while loading"),
        (["check-strategy"], "plug.py:os_exit", "os._exit(0)"),
        (["check-strategy", "--json"], "plug.py:sys_exit", "SystemExit(0)"),
        (["check-strategy", "--role", "chain"], "exits_at_import.py:f", "SystemExit(0)"),
        (["check-strategy", "--role", "chain"], "plug.py:raises_exit", "SystemExit(3)"),
    ],
)
def test_a_plugin_that_exits_is_exit_code_2_and_one_line_naming_it(
    plugin: Path, command: list[str], strategy: str, said: str
) -> None:
    limit = "--cycles" if "check" in command[0] else "--max-steps"
    done = cli(plugin.parent, *command, strategy, limit, "5")
    assert done.returncode == 2, done
    assert done.stdout == ""
    one_error_line(done.stderr, f"strategy {strategy!r}", said, "never ends the process")


@pytest.mark.parametrize(
    "command", [["simulate", "--json", "--escapee"], ["check-strategy", "--json"]]
)
def test_what_a_plugin_prints_goes_to_stderr_never_into_the_json(
    plugin: Path, command: list[str]
) -> None:
    limit = "--cycles" if "check" in command[0] else "--max-steps"
    done = cli(plugin.parent, *command, "plug.py:loud", limit, "3")
    assert done.returncode == 0, done.stderr
    json.loads(done.stdout)  # the JSON, nothing else
    assert "printed by the plugin" in done.stderr
    assert "written to fd 1 by the plugin" in done.stderr
    done = cli(plugin.parent, *command, "prints_at_import.py:f", limit, "2")
    assert done.returncode == 0, done.stderr
    json.loads(done.stdout)
    assert "printed as it is imported" in done.stderr


# --- --decision-timeout: a plugin that hangs fails the game, naming it ------------------------


@pytest.mark.parametrize(
    "args",
    [
        ["simulate", "--escapee", "plug.py:sleeps"],
        ["simulate", "--json", "--chain", "plug.py:spins"],
        ["check-strategy", "plug.py:sleeps"],
        ["experiment", *GAMES, "--escapees", "plug.py:sleeps", "--chains", "random", "--jobs", "2"],
    ],
)
def test_a_plugin_that_hangs_fails_past_the_decision_timeout(plugin: Path, args: list[str]) -> None:
    if args[0] == "experiment":
        args = [*args, "--out", str(plugin.parent / "run")]
    done = cli(plugin.parent, *args, "--decision-timeout", "0.3", timeout=60)
    assert done.returncode == 2, done
    strategy = next(a for a in args if a.startswith("plug.py:"))
    said = f"strategy {strategy!r} took longer than 0.3 s"
    one_error_line(done.stderr, said, "--decision-timeout")


@pytest.mark.parametrize("command", [["simulate", "--escapee"], ["check-strategy", "--json"]])
def test_a_plugin_that_swallows_its_overrun_still_ends_with_one_line(
    plugin: Path, command: list[str]
) -> None:
    done = cli(plugin.parent, *command, "plug.py:stubborn", "--decision-timeout", "0.3")
    assert done.returncode == 2 and done.stdout == "", done
    said = "strategy 'plug.py:stubborn' took longer than 0.3 s"
    one_error_line(done.stderr, said, "would not stop")


def test_the_decision_timeout_has_a_default_and_its_reason_in_the_help(plugin: Path) -> None:
    for command in ("simulate", "experiment", "check-strategy"):
        shown = "".join(cli(plugin.parent, command, "--help").stdout.split())  # any width
        assert "--decision-timeoutSECONDS" in shown
        assert f"(default{guard.DEFAULT_DECISION_TIMEOUT:g}:abuilt-instrategy" in shown


def error_on_a_thread(call: object, limit: float) -> BaseException | None:
    """What `guarded` raises for `call` on a thread that is not the main one (a Dask
    worker plays on one), where no signal can reach the plugin."""
    guard.set_decision_timeout(limit)
    caught: list[BaseException] = []

    def play() -> None:
        try:
            guard.guarded("x.py:f", "deciding", call)  # type: ignore[arg-type]
        except StrategyError as exc:
            caught.append(exc)

    try:
        player = threading.Thread(target=play)
        player.start()
        player.join(10)
    finally:
        guard.set_decision_timeout(None)
    return caught[0] if caught else None


def test_the_time_limit_holds_off_the_main_thread_too() -> None:
    error = error_on_a_thread(lambda: time.sleep(30), 0.2)
    assert isinstance(error, guard.DecisionTimeout)
    assert "'x.py:f' took longer than 0.2 s" in str(error)


def test_an_exit_within_a_plugin_on_a_helper_thread_is_an_error_too() -> None:
    error = error_on_a_thread(lambda: os._exit(4), 5.0)
    assert isinstance(error, guard.PluginExit) and "called os._exit(4)" in str(error)


# --- experiment: a dead worker is noticed, its game played again -----------------------------


def test_a_worker_killed_as_by_the_oom_killer_is_noticed_and_its_game_played_again(
    plugin: Path,
) -> None:
    done, out = experiment(plugin, "killed_once", "--chains", "random,tagging-ends", "--jobs", "2")
    assert done.returncode == 0, done.stderr
    assert (
        "was killed by SIGKILL (as the out-of-memory killer does) while playing experiment"
        in done.stderr
    )
    assert "; playing it again" in done.stderr
    assert len(load_results(out / "results.csv")) == 4


def test_a_game_that_kills_its_worker_twice_is_one_line_and_the_rows_done_stay(
    plugin: Path,
) -> None:
    done, out = experiment(plugin, "kills_at_5", "--chains", "random,tagging-ends", "--jobs", "1")
    assert done.returncode == 1, done.stderr
    last = done.stderr.splitlines()[-1]
    assert "Traceback" not in done.stderr
    assert "the second time for this game" in last and "5 agents" in last
    rows = load_results(out / "results.csv")
    assert all(r["agents"] == 3 for r in rows)
    assert f"the {len(rows)} of 4 games done are kept in {out / 'results.csv'}" in last


def test_a_plugin_error_in_a_worker_keeps_the_rows_and_says_so(plugin: Path) -> None:
    done, _ = experiment(plugin, "os_exit", "--chains", "random")
    assert done.returncode == 2, done
    one_error_line(done.stderr, "called os._exit(0)", "games done are kept in")


# --- Ctrl-C and SIGTERM always end a run -------------------------------------------------------


@pytest.mark.parametrize("first", [signal.SIGINT, signal.SIGTERM])
def test_signals_over_and_over_while_the_run_stops_still_end_it_with_130(
    plugin: Path, first: signal.Signals
) -> None:
    out = plugin.parent / "run"
    proc = subprocess.Popen(
        chaincatch_argv("experiment", "--agents", "6", "--experiments", "4", "--max-steps",
                        "100000", "--quiet", "--escapees", "plug.py:slow", "--chains", "random",
                        "--jobs", "2", "--out", str(out)),
        cwd=plugin.parent, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip

    def two_workers() -> list[int] | None:
        found = children_of(proc.pid)
        return found if len(found) >= 2 else None

    try:
        workers = wait_for(two_workers, "the run's workers to start", 30, while_running=proc)
        proc.send_signal(first)
        deadline = time.monotonic() + 20
        while proc.poll() is None and time.monotonic() < deadline:
            proc.send_signal(signal.SIGTERM if first == signal.SIGINT else signal.SIGINT)
            time.sleep(0.002)
        _, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, err
    assert err.count("\n") == 1 and "interrupted" in err, err
    for worker in workers:
        assert (
            not Path(f"/proc/{worker}").exists()
            or "Z" in Path(f"/proc/{worker}/stat").read_text().split(")")[-1][:3]
        )


def test_a_stop_outside_the_games_is_one_line_and_130(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """Ctrl-C while the shortest row is played again, or while the outputs are written."""
    from chaincatch.cli import main
    from chaincatch.experiment import cli as experiment_cli

    def interrupted(*args: object, **kwargs: object) -> int:
        raise KeyboardInterrupt

    monkeypatch.setattr(experiment_cli, "main", interrupted)
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        code = main(["experiment", "--quiet", "--out", str(tmp_path / "run")])
        ignored = [signal.getsignal(s) for s in before]
    finally:
        for signum, handler in before.items():
            signal.signal(signum, handler)
    err = capsys.readouterr().err
    assert code == 130 and err.count("\n") == 1 and "interrupted; every row in" in err, err
    assert ignored == [signal.SIG_IGN, signal.SIG_IGN]  # more signals cannot cut it short


def test_a_stop_while_the_command_is_still_importing_is_one_line_and_130(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Importing experiment's module (numpy, the pool...) takes a second on a loaded machine:
    a Ctrl-C then was a traceback of the import."""
    from chaincatch import cli

    def importing(only: str | None = None) -> object:
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "build_parser", importing)
    assert cli.main(["experiment", "--quiet"]) == 130
    assert capsys.readouterr().err == "chaincatch experiment: interrupted\n"


def test_the_pool_plays_each_game_once_and_forks_nothing_for_no_game(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from chaincatch.experiment.pool import death, rows_in_pool

    forks: list[int] = []
    real_fork = os.fork

    def counted_fork() -> int:
        forks.append(1)
        return real_fork()

    monkeypatch.setattr(os, "fork", counted_fork)

    def never_lost(game: object, how: str) -> None:
        raise AssertionError(f"{game} lost: {how}")

    assert list(rows_in_pool(abs, [], 4, never_lost)) == [] and forks == []
    assert sorted(rows_in_pool(abs, [-1, -2, -3, -4, -5], 2, never_lost)) == [1, 2, 3, 4, 5]
    assert len(forks) == 2
    assert death(-9) == "was killed by SIGKILL (as the out-of-memory killer does)"
    assert death(3) == "exited with code 3"
