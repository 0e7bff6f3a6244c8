"""A plugin call, held: it cannot end the process that plays it, nor hold it for ever.

A strategy plugin runs in the process that plays (the simulator, an experiment worker, an
agent process), so while it loads and while it decides (`guarded`):

- it cannot end the process: `sys.exit`, `SystemExit` and `os._exit` become a
  `PluginExit` naming it (a plugin that exited used to leave `simulate` and
  `check-strategy` with exit code 0 and no output, a result that lies). A thread the
  plugin starts is held too: its `os._exit` ends that thread alone, and the plugin's
  next call is that `PluginExit` (`sys.exit` in a thread ends only the thread anyway);
- it has a time limit, `set_decision_timeout` (`--decision-timeout`): past it, a
  `DecisionTimeout` naming it. On the main thread a SIGALRM timer interrupts the plugin
  (pure Python, `time.sleep`, the next bytecode after a long C call) and fires again every
  half second; a plugin that swallows it for STUBBORN_GRACE_S more ends its process, with
  one line and exit code 2. On any other thread (a Dask worker) the call runs on that
  thread's helper thread (one for all its calls), which is abandoned if it overruns.
"""

from __future__ import annotations

import argparse
import os
import queue
import signal
import sys
import threading
import time
import weakref
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, NoReturn, TypeVar

from chaincatch.checks import seconds
from chaincatch.errors import StrategyError

T = TypeVar("T")

# Far above what a strategy needs (a built-in decides for 1000 agents in under 0.05 s on
# one core: 200 times less), well below the time after which a user takes a run for hung.
DEFAULT_DECISION_TIMEOUT = 10.0
DECISION_TIMEOUT_HELP = (
    "the time one call of a strategy plugin may take, in seconds (default "
    f"{DEFAULT_DECISION_TIMEOUT:g}: a built-in strategy decides for 1000 agents in under "
    "0.05 s, so only a plugin that hangs or crawls reaches it); past it the game fails "
    "with a line that names the plugin"
)


REPEAT_S = 0.5  # past the limit, the timer fires again this often
STUBBORN_GRACE_S = 2.0  # a plugin that swallows the overrun this long ends its process


class PluginExit(StrategyError):
    """A plugin tried to end the process (sys.exit, SystemExit, os._exit)."""


class DecisionTimeout(StrategyError):
    """A plugin took longer than the decision time limit (`--decision-timeout`)."""


class _Exited(BaseException):
    """os._exit called by a plugin (a BaseException: a plugin's `except Exception` must
    not swallow it)."""

    def __init__(self, code: int) -> None:
        super().__init__(code)
        self.code = code


class _Overran(BaseException):
    """The decision time limit ran out in the middle of a plugin."""


_limit: float | None = None  # the decision time limit of this process, in seconds
_inside = threading.local()  # .depth: plugin calls under way on this thread; .name: whose
_real_exit = os._exit
_real_start = threading.Thread.start
_thread_exits: list[tuple[str, int]] = []  # (plugin, code): os._exit in a plugin's thread


def add_decision_timeout_option(parser: argparse.ArgumentParser) -> None:
    """`--decision-timeout SECONDS`, for a command that plays strategies in its process."""
    parser.add_argument(
        "--decision-timeout",
        type=seconds,
        default=DEFAULT_DECISION_TIMEOUT,
        metavar="SECONDS",
        help=DECISION_TIMEOUT_HELP,
    )


def set_decision_timeout(seconds: float | None) -> None:
    """The time limit of every plugin call in this process from now on (None: none)."""
    global _limit
    _limit = seconds


def _guarded_exit(status: int) -> NoReturn:
    """os._exit, but within a plugin or a thread it started: an error that names it, not
    the end of the process."""
    if getattr(_inside, "depth", 0) or getattr(_inside, "plugin_thread", None):
        raise _Exited(status)
    _real_exit(status)


def _guarded_start(thread: threading.Thread) -> None:
    """Thread.start, but a thread started within a plugin call is the plugin's: its
    os._exit ends it alone, and is said at the plugin's next call."""
    name = getattr(_inside, "name", None) if getattr(_inside, "depth", 0) else None
    if name is not None:
        run = thread.run

        def held() -> None:
            _inside.plugin_thread = name
            try:
                run()
            except _Exited as exc:
                _thread_exits.append((name, exc.code))

        thread.run = held  # type: ignore[method-assign]
    _real_start(thread)


@contextmanager
def _exits_refused(name: str | None = None) -> Iterator[None]:
    os._exit = _guarded_exit  # stays: outside a plugin it is the real os._exit
    threading.Thread.start = _guarded_start  # type: ignore[method-assign,assignment]  # stays
    outer = getattr(_inside, "name", None)
    _inside.depth = getattr(_inside, "depth", 0) + 1
    _inside.name = name or outer
    try:
        yield
    finally:
        _inside.depth -= 1
        _inside.name = outer


def _check_threads() -> None:
    """PluginExit for an os._exit that a plugin's thread called since the last call."""
    if _thread_exits:
        name, code = _thread_exits.pop(0)
        raise PluginExit(
            f"a thread of strategy {name!r} called os._exit({code}): a strategy returns its "
            "costs and never ends the process; remove the exit"
        )


@dataclass
class _Timed:
    """The plugin call under way on the main thread, and when its time ran out."""

    name: str
    what: str
    limit: float
    ran_out: float | None = None


def _on_alarm(signum: int, frame: object) -> None:
    timed = getattr(_inside, "timed", None)
    if timed is None:
        return
    now = time.monotonic()
    if timed.ran_out is None:
        timed.ran_out = now
    elif now - timed.ran_out >= STUBBORN_GRACE_S:  # it swallowed every _Overran so far
        print(
            f"chaincatch: error: strategy {timed.name!r} took longer than {timed.limit:g} s "
            f"while {timed.what} (--decision-timeout) and would not stop; ending the process",
            file=sys.stderr,
            flush=True,
        )
        _real_exit(2)
    raise _Overran


def _limited(call: Callable[[], T], timed: _Timed | None) -> T:
    """`call()` within `timed.limit` seconds (_Overran past it), on the main thread by a
    timer that fires again every REPEAT_S, in case the plugin swallows the first."""
    if timed is None:
        return call()
    if threading.current_thread() is not threading.main_thread():
        return _on_helper_thread(call, timed.limit)
    if signal.getsignal(signal.SIGALRM) is not _on_alarm:
        signal.signal(signal.SIGALRM, _on_alarm)
    _inside.timed = timed
    signal.setitimer(signal.ITIMER_REAL, timed.limit, REPEAT_S)
    try:
        return call()
    finally:
        _inside.timed = None  # first: an alarm from here on does nothing
        signal.setitimer(signal.ITIMER_REAL, 0)


class _Helper:
    """The one thread that runs the plugin calls of one other thread (a Dask worker's task
    thread), so that a call is not a thread started. Its calls come one at a time, from
    the thread that owns it, which waits for each; one that overruns is left to finish
    there, and the owner's next call takes a new helper. A helper ends with its owner (the
    owner's thread-local goes, and the finalizer sends it its stop)."""

    def __init__(self) -> None:
        self.pid = os.getpid()  # a fork keeps the owner's thread-local, not this thread
        self.calls: queue.SimpleQueue[Callable[[], None] | None] = queue.SimpleQueue()
        self.thread = threading.Thread(
            target=_serve, args=(self.calls,), name="chaincatch-plugin", daemon=True
        )
        _real_start(self.thread)  # not a plugin's thread: it serves all of its owner's
        weakref.finalize(self, self.calls.put, None)


def _serve(calls: queue.SimpleQueue[Callable[[], None] | None]) -> None:
    while (call := calls.get()) is not None:
        call()


def _helper() -> _Helper:
    """This thread's helper, made on its first plugin call (again after an overrun)."""
    helper: _Helper | None = getattr(_inside, "helper", None)
    if helper is None or helper.pid != os.getpid():
        helper = _inside.helper = _Helper()
    return helper


def _on_helper_thread(call: Callable[[], T], limit: float) -> T:
    """`call()` on this thread's helper, waited for `limit` seconds: no thread but the main
    one can take a signal, and a thread cannot be stopped, so one that overruns is left."""
    outcome: list[tuple[bool, Any]] = []
    done = threading.Event()
    name = getattr(_inside, "name", None)

    def run() -> None:
        try:
            with _exits_refused(name):
                outcome.append((True, call()))
        except BaseException as exc:  # handed to the caller below
            outcome.append((False, exc))
        finally:
            done.set()

    _helper().calls.put(run)
    if not done.wait(limit):
        _inside.helper = None  # busy with the overrun for good, maybe: the next call's is new
        raise _Overran
    ok, value = outcome[0]
    if ok:
        return value  # type: ignore[no-any-return]
    raise value


def guarded(name: str, what: str, call: Callable[[], T]) -> T:
    """`call()`, the plugin `name` loading or deciding (`what`: "deciding", ...), with its
    exits and overruns made errors that name it; any exception of its own is a
    StrategyError too."""
    limit = _limit
    _check_threads()
    try:
        with _exits_refused(name):
            return _limited(call, None if limit is None else _Timed(name, what, limit))
    except _Exited as exc:
        raise PluginExit(
            f"strategy {name!r} called os._exit({exc.code}) while {what}: a strategy returns "
            "its costs and never ends the process; remove the exit"
        ) from None
    except SystemExit as exc:
        raise PluginExit(
            f"strategy {name!r} raised SystemExit({exc.code!r}) (sys.exit?) while {what}: a "
            "strategy returns its costs and never ends the process; remove the exit"
        ) from None
    except _Overran:
        raise DecisionTimeout(
            f"strategy {name!r} took longer than {limit:g} s while {what} "
            "(--decision-timeout); make it faster, or give a longer --decision-timeout"
        ) from None
