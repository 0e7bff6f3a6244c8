"""The local worker pool of `chaincatch experiment`: bounded, supervised, stoppable, never
orphaned.

- Its size (`pool_size`, pure) is what `--jobs` asks, or the cores, but never more than
  one worker per game left to play, nor `JOBS_PER_CORE` per core unless `--force-jobs`
  (`--jobs 100000` once forked 100 000 workers for 25 games).
- Each worker plays one game at a time, handed to it on its own pipe, so the parent
  always knows which game a worker holds. The parent waits on the pipes and on the
  workers' sentinels at once: a worker that dies, whatever killed it (SIGKILL from the
  out-of-memory killer, `os._exit`), is seen at once, its game is reported to `lost` and
  played again by a new worker. (`multiprocessing.Pool` replaces a dead worker but loses
  its task, and the run waited for it forever.)
- A worker ignores Ctrl-C (the parent takes it) and dies with its parent: on Linux the
  kernel sends it SIGKILL when the parent dies (`PR_SET_PDEATHSIG`), elsewhere a thread
  of the worker watches its parent; a parent that died before that was set up is caught
  by `getppid`.
- Stopping is SIGKILL to every worker and a bounded wait for each (a game half played is
  worth nothing: its row is written by the parent only once it is whole). Ctrl-C or
  SIGTERM during a fork or the stop is kept, not ignored, and raised once the short
  block is over (`signals_held`): the run always ends, with exit code 130.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess
from typing import Any

from chaincatch.errors import ChainCatchError
from chaincatch.protocol.transport import ignore_signals
from chaincatch.stopping import on_stop_signals

JOBS_PER_CORE = 4  # more workers than this per core only slow every game down
PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
PARENT_POLL_S = 0.5
REAP_S = 5.0  # a worker sent SIGKILL is gone in microseconds; this bounds a stuck kernel


def pool_size(
    asked: int | None, games: int, cores: int, force: bool = False, fit: int | None = None
) -> tuple[int, str]:
    """The number of workers for `games` games and the line that says why it is not `asked`
    ("" when it is, or when nothing was asked and only the games cut it). `fit`: how many
    games fit in memory at once (--max-memory), a cap that --force-jobs does not lift."""
    limit = JOBS_PER_CORE * max(1, cores)
    wanted = max(1, cores) if asked is None else asked
    size = max(1, min(wanted if force else min(wanted, limit), games, fit or wanted))
    who = "every core" if asked is None else f"--jobs {asked}"
    if fit is not None and size == max(1, fit) < min(wanted, games):
        return size, f"{who} capped at {size} workers: {fit} games at once fit in --max-memory"
    if asked is None or size == asked:
        return size, ""
    if size < min(asked, games):
        return size, (
            f"--jobs {asked} capped at {size} workers: at most {JOBS_PER_CORE} per core "
            f"({cores} cores here); --force-jobs to use more"
        )
    return size, f"--jobs {asked}: {size} workers, one per game left to play"


def cores() -> int:
    """The cores this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


@dataclass
class Worker:
    """A worker process, its end of the pipe, and the game it plays now (None: idle)."""

    process: BaseProcess
    pipe: Connection
    game: Any = None


def rows_in_pool(
    work: Callable[[Any], Any],
    todo: list[Any],
    jobs: int,
    lost: Callable[[Any, str], None],
) -> Iterator[Any]:
    """`work(game)` for every game of `todo` on `jobs` worker processes, as they finish.

    A worker that dies is replaced, and `lost(game, how)` is told which game it held and
    how it died ("killed by SIGKILL"); the game is played again unless `lost` raises. A
    ChainCatchError in a game (a plugin's error) stops the pool and goes on up.
    """
    queue = deque(todo)
    workers: list[Worker] = []
    try:
        for _ in range(min(max(1, jobs), len(todo))):  # no game left: no worker
            with signals_held():
                workers.append(start_worker(work))
        for worker in workers:
            hand_out(worker, queue)
        while busy := [w for w in workers if w.game is not None]:
            wait([w.pipe for w in busy] + [w.process.sentinel for w in busy])
            for worker in busy:
                row = outcome(worker, lost, queue)
                if worker.game is None:  # done or dead: its next game, before its row
                    if not worker.process.is_alive():
                        with signals_held():
                            workers[workers.index(worker)] = worker = start_worker(work)
                    hand_out(worker, queue)
                if row is not None:
                    yield row
    finally:
        with signals_held():
            stop_workers(workers)


def outcome(worker: Worker, lost: Callable[[Any, str], None], queue: deque[Any]) -> Any:
    """The row `worker` sent back (None: none yet, or it died: its game is queued again)."""
    if worker.pipe.poll():
        try:
            kind, value = worker.pipe.recv()
        except (EOFError, OSError):
            pass  # it died in the middle of sending: the game was not played
        else:
            worker.game = None
            if kind == "error":
                raise value
            if kind == "crash":
                raise RuntimeError(f"an experiment worker failed:\n{value}")
            return value
    if worker.process.is_alive():
        return None
    worker.process.join(REAP_S)
    game, worker.game = worker.game, None
    lost(game, death(worker.process.exitcode))
    queue.appendleft(game)
    return None


def death(exitcode: int | None) -> str:
    """How a worker died, in words."""
    if exitcode is None:
        return "died"
    if exitcode < 0:
        name = signal.Signals(-exitcode).name
        oom = " (as the out-of-memory killer does)" if -exitcode == signal.SIGKILL else ""
        return f"was killed by {name}{oom}"
    return f"exited with code {exitcode}"


def hand_out(worker: Worker, queue: deque[Any]) -> None:
    if queue:
        worker.game = queue.popleft()
        worker.pipe.send(worker.game)


def start_worker(work: Callable[[Any], Any]) -> Worker:
    mine, theirs = multiprocessing.Pipe()
    process = multiprocessing.Process(
        target=serve, args=(theirs, work, os.getpid()), name="chaincatch-worker", daemon=True
    )
    process.start()
    theirs.close()
    return Worker(process, mine)


def serve(pipe: Connection, work: Callable[[Any], Any], parent: int) -> None:
    """A worker's loop: play each game handed to it and send back its row (or its error)."""
    worker_setup(parent)
    while (game := pipe.recv()) is not None:
        try:
            answer = ("row", work(game))
        except ChainCatchError as exc:
            answer = ("error", exc)
        except Exception:
            answer = ("crash", traceback.format_exc())
        pipe.send(answer)


def stop_workers(workers: list[Worker]) -> None:
    """End every worker now (SIGKILL: nothing of a game half played is kept) and reap it."""
    for worker in workers:
        if worker.process.is_alive():
            os.kill(worker.process.pid or 0, signal.SIGKILL)
    for worker in workers:
        worker.process.join(REAP_S)
        worker.pipe.close()


@contextmanager
def signals_held() -> Iterator[None]:
    """Within the block, Ctrl-C and SIGTERM wait: a short piece of work that must not be cut
    in half (a fork, a row written, the stop) ends first, then KeyboardInterrupt."""
    if threading.current_thread() is not threading.main_thread():
        yield  # signals are the main thread's
        return
    kept: list[int] = []
    previous = on_stop_signals(lambda signum, _: kept.append(signum))
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        if kept:
            raise KeyboardInterrupt


def stopped_for_good() -> None:
    """The run has stopped and only says so on its way out: more Ctrl-C or SIGTERM must not
    cut that line short, nor kill the process by SIGTERM while Python shuts down (it puts
    back the default handlers), which would lose the exit code 130."""
    if threading.current_thread() is threading.main_thread():
        ignore_signals()


def worker_setup(parent: int) -> None:
    """Run first in every worker: its signals, and its death with `parent`."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # the parent's handler is inherited
    die_with_parent(parent)


def die_with_parent(parent: int) -> None:
    if not _death_signal_set():
        threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    if os.getppid() != parent:  # the parent died before the death signal was set
        os._exit(1)


def _death_signal_set() -> bool:
    if not sys.platform.startswith("linux"):
        return False
    libc = ctypes.CDLL(None, use_errno=True)
    return int(libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)) == 0


def _watch_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(PARENT_POLL_S)
    os._exit(1)
