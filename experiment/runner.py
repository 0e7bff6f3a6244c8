"""Playing a run's games: in parallel, with a progress bar, resumable.

The I/O edge of the experiment. `execute` checks DIR/run.json (a directory holds one run:
the same options or a clear refusal), skips the games already in results.csv, plays the
others on `jobs` worker processes (pool.py) and appends each game's row the moment it
comes back. A game whose worker died is said and played again, once; a second death is
one line, the rows so far kept. Ctrl-C (or SIGTERM) stops the workers at any moment (a
row is written whole first); every row written so far is whole, and the same command
resumes.
"""

from __future__ import annotations

import fcntl
import json
import os
import random
import signal
import sys
import time
from collections import Counter
from collections.abc import Callable, Generator, Iterator
from contextlib import closing, contextmanager
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from types import FrameType
from typing import Any

from chaincatch import compiled
from chaincatch.agent.guard import DEFAULT_DECISION_TIMEOUT, set_decision_timeout
from chaincatch.coordinator.engine import simulate
from chaincatch.errors import ConfigError, GameError, StrategyError, TransportError
from chaincatch.experiment.dask_pool import SchedulerLost
from chaincatch.experiment.plan import Game, Plan
from chaincatch.experiment.pool import (
    cores,
    pool_size,
    rows_in_pool,
    signals_held,
    stopped_for_good,
)
from chaincatch.experiment.results import (
    ResultsWriter,
    Row,
    load_results,
    render_results,
    row_from_result,
    row_key,
    write_atomic,
)
from chaincatch.experiment.resume import (
    RUN_FORMAT,
    check_run_file,
    checked_rows,
    differences,
    replay_problem,
)
from chaincatch.protocol.memory import DEFAULT_LIMIT, check_memory
from chaincatch.protocol.params import Params, make_params
from chaincatch.stopping import Stopped

RUN_FILE = "run.json"
RESULTS_FILE = "results.csv"
LOCK_FILE = ".lock"
DEATHS_PER_GAME = 2  # a game that kills its worker twice is not bad luck: it is the game


@dataclass(frozen=True)
class Summary:
    """What a call of `execute` did."""

    total: int
    skipped: int  # already in results.csv
    played: int
    rows: list[Row]  # every row of the run, old and new


def game_params(game: Game, plan: Plan) -> Params:
    return make_params(literal=plan.literal, **dict(plan.options), **game.params_given())


def play(game: Game, plan: Plan, decision_timeout: float | None = None) -> Row:
    """Play one game (in a worker) and return its row; `decision_timeout`: the time limit
    of each plugin call (agent/guard.py), None to keep this process's."""
    if decision_timeout is not None:
        set_decision_timeout(decision_timeout)
    compiled.always()  # numba's start-up, paid once for the worker's games
    params = game_params(game, plan)
    start = time.perf_counter()
    result = simulate(params)
    return row_from_result(game, result, time.perf_counter() - start)


def check_plan(plan: Plan, max_memory: int = DEFAULT_LIMIT) -> int:
    """The memory one game of `plan` needs at most; ConfigError before anything is played
    if a game of the plan cannot be made, or would need more than `max_memory`."""
    games = plan.games()
    for game in (min(games, key=lambda g: g.agents), max(games, key=lambda g: g.agents)):
        needed = check_memory(game_params(game, plan), max_memory, "simulate")
    return needed


def claim_directory(out: Path, plan: Plan) -> None:
    """Make DIR hold this run: write run.json, or check that the one there is this run's."""
    run_file = out / RUN_FILE
    wanted = {"format": RUN_FORMAT, **plan.identity()}
    if not run_file.exists():
        if (out / RESULTS_FILE).exists():
            raise ConfigError(
                f"{out} has a {RESULTS_FILE} but no {RUN_FILE}, so its options are unknown; "
                "use another --out"
            )
        write_atomic(run_file, json.dumps(wanted, indent=2) + "\n")
        return
    try:
        found = json.loads(run_file.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError):
        raise ConfigError(f"{run_file} is not JSON; use another --out") from None
    shown = differences(check_run_file(found, str(run_file)), wanted)
    if shown:
        raise ConfigError(
            f"{out} holds a run with other options ({shown}); "
            "rerun with the same options to resume, or use another --out"
        )


def pending(games: list[Game], rows: list[Row]) -> list[Game]:
    """The games not yet in results.csv, in a fixed shuffled order (an honest time left)."""
    done = {row_key(r) for r in rows}
    todo = [g for g in games if g.key not in done]
    random.Random(len(games)).shuffle(todo)
    return todo


def execute(
    plan: Plan,
    out: Path,
    jobs: int | None,
    progress: bool = True,
    play_games: bool = True,
    dask: str | None = None,
    force_jobs: bool = False,
    max_memory: int = DEFAULT_LIMIT,
    decision_timeout: float = DEFAULT_DECISION_TIMEOUT,
) -> Summary:
    """Play every game of `plan` not yet in DIR/results.csv; raise Stopped on Ctrl-C.

    With `play_games` false, play none: just the rows already there. With `dask`, the
    games go to the Dask scheduler at that address instead of a local pool. `jobs` is
    what was asked (None: every core); the pool is bounded by pool.py, and by the games
    whose arenas fit in `max_memory` at once.
    """
    per_game = check_plan(plan, max_memory)
    set_decision_timeout(decision_timeout)  # the replayed row's game is played here
    make_directory(out)
    with exclusive(out):
        claim_directory(out, plan)
        games = plan.games()
        rows = done_rows(out / RESULTS_FILE, plan, games)
        todo = pending(games, rows) if play_games else []
        skipped = len(rows)
        fit = max(1, max_memory // max(1, per_game))
        size = workers(jobs, len(todo), force_jobs, dask, fit) if todo else 1
        work = partial(play, plan=plan, decision_timeout=decision_timeout)
        with (
            closing(progress_bar(len(games), skipped, progress and bool(todo))) as bar,
            ended_early(rows, games, out),
            stop_on_sigterm(),
            ResultsWriter(out / RESULTS_FILE) as writer,
            closing(play_all(work, todo, size, dask)) as played,
        ):
            record_rows(played, writer, rows, bar)
    return Summary(len(games), skipped, len(todo), rows)


def record_rows(played: Iterator[Row], writer: ResultsWriter, rows: list[Row], bar: Any) -> None:
    """Append each game's row to results.csv and to `rows` as it comes back."""
    for row in played:
        with signals_held():  # a stop waits for the row: it is written whole
            writer.append(row)
            rows.append(row)
        bar.update(1)


def done_rows(path: Path, plan: Plan, games: list[Game]) -> list[Row]:
    """The rows of results.csv that are games of the run, checked against the plan
    (resume.py); a repeated game's later rows are reported and dropped from the file."""
    found = load_results(path)
    max_steps = game_params(games[0], plan).max_steps
    rows, notes = checked_rows(found, games, max_steps, path)
    for note in notes:
        print(f"chaincatch experiment: {note}", file=sys.stderr)
    if notes:
        write_atomic(path, render_results(rows))
    if rows:
        replay_shortest(rows, plan, games, path)
    return rows


def replay_shortest(rows: list[Row], plan: Plan, games: list[Game], path: Path) -> None:
    """Play the shortest row's game again: ConfigError if it comes out otherwise."""
    planned = {g.key: g for g in games}
    i, row = min(enumerate(rows), key=lambda item: item[1]["tc"])
    problem = replay_problem(row, play(planned[row_key(row)], plan), f"{path}:{i + 2}")
    if problem:
        raise ConfigError(problem)


def make_directory(out: Path) -> None:
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:  # a file in the way, no permission
        raise ConfigError(f"--out {out}: cannot make this directory ({exc.strerror})") from None


@contextmanager
def exclusive(out: Path) -> Iterator[None]:
    """Hold DIR/.lock: two runs appending to one results.csv would play games twice."""
    fd = os.open(out / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ConfigError(
                f"another chaincatch experiment is running in {out}; wait for it or use another --out"
            ) from None
        yield
    finally:
        os.close(fd)


@contextmanager
def ended_early(rows: list[Row], games: list[Game], out: Path) -> Iterator[None]:
    """Every way a run ends before its last game, as one line that says how far it got:
    Stopped (Ctrl-C, SIGTERM), or the error with the rows kept and how to resume."""
    try:
        yield
    except KeyboardInterrupt:
        stopped_for_good()
        done, total = len(rows), len(games)
        raise Stopped(f"{done} of {total} games done", done, total) from None
    except GameLost as lost:
        raise GameError(f"{lost}; {kept(rows, games, out)}") from None
    except SchedulerLost as lost:
        again = "start the scheduler and its workers again and run the same command"
        raise TransportError(f"{lost}; {kept(rows, games, out, again)}") from None
    except StrategyError as exc:  # a plugin's error in a game: the rows so far stay
        raise type(exc)(f"{exc}; {kept(rows, games, out)}") from None


def kept(
    rows: list[Row], games: list[Game], out: Path, again: str = "run the same command again"
) -> str:
    return (
        f"the {len(rows)} of {len(games)} games done are kept in {out / RESULTS_FILE}; "
        f"{again} to resume"
    )


class GameLost(Exception):
    """A game killed its worker DEATHS_PER_GAME times."""


def play_all(
    work: Callable[[Game], Row], todo: list[Game], jobs: int, dask: str | None = None
) -> Generator[Row]:
    """The rows of `todo` as they finish: on Dask, or on a local pool of worker processes
    (one job too: a worker that dies is then a game played again, not the run lost)."""
    if dask is not None:
        from chaincatch.experiment.dask_pool import rows_on_dask

        yield from rows_on_dask(work, todo, dask)
        return
    yield from rows_in_pool(work, todo, jobs, lost_game(Counter()))


def lost_game(deaths: Counter[tuple[int, str, str]]) -> Callable[[Game, str], None]:
    """What to do with a game whose worker died: say so and play it again, or, the second
    time, give up with GameLost."""

    def lost(game: Game, how: str) -> None:
        deaths[game.key] += 1
        what = f"a worker {how} while playing {describe_game(game)}"
        if deaths[game.key] >= DEATHS_PER_GAME:
            raise GameLost(
                f"{what}, the second time for this game: the game itself ends its worker (a "
                "plugin that exits or kills its process, or memory that runs out: fewer --jobs)"
            )
        print(f"chaincatch experiment: {what}; playing it again", file=sys.stderr)

    return lost


def describe_game(game: Game) -> str:
    return (
        f"experiment {game.experiment} ({game.agents} agents, {game.escapee} escapees, "
        f"{game.chain} chain)"
    )


class stop_on_sigterm:
    """Within the block, SIGTERM stops the run as Ctrl-C does."""

    def __enter__(self) -> None:
        self.previous = signal.signal(signal.SIGTERM, raise_interrupt)

    def __exit__(self, *exc: object) -> None:
        signal.signal(signal.SIGTERM, self.previous)


def raise_interrupt(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt


def progress_bar(total: int, done: int, enabled: bool) -> Any:
    from tqdm import tqdm

    tty = sys.stderr.isatty()
    return tqdm(
        total=total,
        initial=done,
        unit="game",
        desc="experiment",
        file=sys.stderr,
        disable=not enabled,
        mininterval=0.5 if tty else 30.0,
        smoothing=0.05,
    )


def workers(asked: int | None, games: int, force: bool, dask: str | None, fit: int) -> int:
    """The pool size for `games` games (pool.py), saying so when it is not what was asked;
    `fit`: the games that fit in --max-memory at once."""
    if dask is not None:
        return 1  # the cluster's business
    size, note = pool_size(asked, games, cores(), force, fit)
    if note:
        print(f"chaincatch experiment: {note}", file=sys.stderr)
    return size
