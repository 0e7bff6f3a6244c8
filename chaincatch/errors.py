"""One error hierarchy for the whole project; every message says how to fix the problem.

The command line prints `chaincatch <command>: error: <message>` and exits with
`exit_code` (2 for bad input, as argparse does), never with a traceback.
"""

from __future__ import annotations

EXIT_INTERRUPTED = 130  # a command stopped by Ctrl-C before it could stop in order (128 + SIGINT)


class ChainCatchError(Exception):
    """Base of every error this project raises on purpose."""

    exit_code = 2


class ConfigError(ChainCatchError):
    """Options, a scenario, a robot or deployment file that cannot be used as given."""


class ScenarioError(ConfigError):
    """A scenario file that is malformed or breaks a rule (an agent in a wall, two in a cell)."""


class ProtocolError(ChainCatchError):
    """A message or frame that fails validation on decode."""


class GameError(ChainCatchError):
    """The game cannot start or go on (e.g. robots that never joined)."""

    exit_code = 1


class TooLate(GameError):
    """A seat asked of a game that is already over: the robot played nothing and nothing
    went wrong with it (`play` stopped before every agent was seated does not count it as a
    failure; an agent with --stay waits for the next game instead)."""

    exit_code = 3


class TransportError(ChainCatchError):
    """A Zenoh session, serial port or socket that cannot be opened."""

    exit_code = 1


class StrategyError(ChainCatchError):
    """A strategy plugin that cannot be loaded, raises, or returns what a strategy must not
    (a wrong shape, NaN, an illegal cell); the message names the plugin."""
