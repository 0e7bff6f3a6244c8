"""The local worker pool of `chaincatch experiment`: bounded, stoppable, never orphaned.

- Its size (`pool_size`, pure) is what `--jobs` asks, or the cores, but never more than
  one worker per game left to play, nor `JOBS_PER_CORE` per core unless `--force-jobs`
  (issue 12: `--jobs 100000` once forked 100 000 workers for 25 games).
- A worker ignores Ctrl-C (the parent takes it and stops the pool with SIGTERM, which
  simply ends a worker) and dies with its parent: on Linux the kernel sends it SIGKILL
  when the parent dies (`PR_SET_PDEATHSIG`), elsewhere a thread of the worker watches
  its parent; a parent that died before that was set up is caught by `getppid`.
- Making the pool forks its workers one by one: a Ctrl-C or SIGTERM in the middle ends
  the workers made so far before it goes on up (the standard pool cleans up only after
  an `Exception`, and KeyboardInterrupt is not one).
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

JOBS_PER_CORE = 4  # more workers than this per core only slow every game down
PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
PARENT_POLL_S = 0.5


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


def rows_in_pool(work: Callable[[Any], Any], todo: list[Any], jobs: int) -> Iterator[Any]:
    """`work(game)` for every game of `todo` on `jobs` worker processes, as they finish."""
    chunk = max(1, min(4, len(todo) // (jobs * 8)))
    pool = start_pool(jobs)
    try:
        yield from pool.imap_unordered(work, todo, chunksize=chunk)
    except BaseException:
        with signals_held():  # a second Ctrl-C must not cut the stop short
            pool.terminate()
        raise
    finally:
        with signals_held():
            pool.close()
            pool.join()


def start_pool(jobs: int) -> Any:
    """A pool of `jobs` workers; interrupted while forking, none of its workers is left."""
    before = set(multiprocessing.active_children())
    try:
        return multiprocessing.Pool(jobs, initializer=worker_setup, initargs=(os.getpid(),))
    except BaseException:
        with signals_held():
            made = [p for p in multiprocessing.active_children() if p not in before]
            for process in made:
                process.terminate()
            for process in made:
                process.join(timeout=5.0)
        raise


@contextmanager
def signals_held() -> Iterator[None]:
    """Within the block, Ctrl-C and SIGTERM are ignored (the run is already stopping)."""
    previous = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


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
