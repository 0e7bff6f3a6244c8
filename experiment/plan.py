"""What an experiment run plays: its agent counts, seeds and strategy combinations.

Pure functions only. A run is `experiments` experiments; experiment i has its own agent
count (spread evenly over FROM:TO) and its own game seed, so its own start positions (the
start cells are drawn from the game seed), and every combination of escapee strategy and
chain method plays that same start: the comparisons are paired by experiment.

A *chain method* is the paper's row of the results table: a chain strategy together with
who catches (case 1, catch by the ends; case 2, catch by any member). The random chain
catches by its ends.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from chaincatch.errors import ConfigError
from chaincatch.protocol.params import (
    CATCH_BY,
    CHAIN_STRATEGIES,
    ESCAPEE_STRATEGIES,
    strategy_name_problem,
)

# chain method -> (chain strategy, catch_by)
CHAIN_METHODS: dict[str, tuple[str, str]] = {
    "random": ("random", "ends"),
    "tagging-ends": ("tagging", "ends"),
    "tagging-any": ("tagging", "any"),
    "variance-ends": ("variance", "ends"),
    "variance-any": ("variance", "any"),
}

# The paper's conclusions ("Experimental Results"), worst performer first.
# Escapees: longer Tc is better, so this is Tc ascending.
PAPER_ESCAPEE_ORDER = ("random", "naive", "k-circle-rotation", "k-circle", "sliding-slope")
# Chain: shorter Tc is better, so this is Tc descending.
PAPER_CHAIN_ORDER = ("random", "variance-ends", "variance-any", "tagging-ends", "tagging-any")

# The paper's run: about 100 experiments, 3 to 100 agents, 25 combinations = 2500 games.
DEFAULT_AGENTS = (3, 100)
DEFAULT_EXPERIMENTS = 100
MAX_EXPERIMENTS = 10_000  # 100 times the paper's run: 250 000 games, planned in memory


@dataclass(frozen=True)
class Game:
    """One game of a run: an experiment's start played with one strategy combination."""

    experiment: int
    agents: int
    seed: int
    escapee: str
    chain: str  # a chain method, a key of CHAIN_METHODS

    @property
    def key(self) -> tuple[int, str, str]:
        return (self.experiment, self.escapee, self.chain)

    def params_given(self) -> dict[str, Any]:
        """The per-game options for `make_params`."""
        strategy, catch_by = chain_method(self.chain)
        return {
            "agents": self.agents,
            "seed": self.seed,
            "escapee": self.escapee,
            "chain": strategy,
            "catch_by": catch_by,
        }


@dataclass(frozen=True)
class Plan:
    """Everything that decides which games a run plays and how (its identity)."""

    agents: tuple[int, int] = DEFAULT_AGENTS
    experiments: int = DEFAULT_EXPERIMENTS
    seed: int = 0
    escapees: tuple[str, ...] = ESCAPEE_STRATEGIES
    chains: tuple[str, ...] = tuple(CHAIN_METHODS)
    literal: bool = False
    options: tuple[tuple[str, Any], ...] = ()  # the other game options given, sorted

    def identity(self) -> dict[str, Any]:
        """A JSON-able description; two runs may share a directory only if these are equal."""
        return {
            "agents": f"{self.agents[0]}:{self.agents[1]}",
            "experiments": self.experiments,
            "seed": self.seed,
            "escapees": list(self.escapees),
            "chains": list(self.chains),
            "literal": self.literal,
            "options": dict(self.options),
        }

    def games(self) -> list[Game]:
        """Every game of the run, experiment by experiment."""
        counts = agent_counts(self.agents[0], self.agents[1], self.experiments)
        return [
            Game(i, n, experiment_seed(self.seed, i), escapee, chain)
            for i, n in enumerate(counts)
            for chain in self.chains
            for escapee in self.escapees
        ]


def parse_agents(text: str) -> tuple[int, int]:
    """`FROM:TO` or a single `N`; FROM <= TO, both at least 2."""
    parts = text.split(":")
    try:
        if len(parts) not in (1, 2):
            raise ValueError
        lo, hi = int(parts[0]), int(parts[-1])
    except ValueError:
        raise ConfigError(f"--agents must be FROM:TO or N, e.g. 3:100 (got {text!r})") from None
    if lo > hi:
        raise ConfigError(f"--agents {text}: FROM ({lo}) is greater than TO ({hi}); swap them")
    if lo < 2:
        raise ConfigError(
            f"--agents {text}: a game needs at least 2 agents, one catcher and one escapee"
        )
    return lo, hi


def parse_names(
    text: str | None,
    known: tuple[str, ...],
    option: str,
    plugin: Callable[[str], bool] | None = None,
) -> tuple[str, ...]:
    """A comma-separated subset of `known` (and of the names `plugin` accepts), in the
    order given; None means all of `known`."""
    if text is None:
        return known
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    unknown = [n for n in names if n not in known and not (plugin and plugin(n))]
    if unknown or not names:
        plugins = ", or plugins" + (" as NAME-ends or NAME-any" if option == "--chains" else "")
        raise ConfigError(
            f"{option}: unknown {', '.join(repr(n) for n in unknown) or 'empty list'}; "
            f"choose from {','.join(known)}{plugins if plugin else ''}"
        )
    if len(set(names)) != len(names):
        raise ConfigError(f"{option}: {text!r} names a strategy twice")
    return names


def check_experiments(k: int) -> int:
    if not 1 <= k <= MAX_EXPERIMENTS:
        raise ConfigError(f"--experiments must be from 1 to {MAX_EXPERIMENTS} (got {k})")
    return k


def agent_counts(lo: int, hi: int, k: int) -> list[int]:
    """K agent counts evenly spaced over [lo, hi], rounded half up (one experiment: lo)."""
    if k == 1:
        return [lo]
    return [int(np.floor(v + 0.5)) for v in np.linspace(lo, hi, k)]


def experiment_seed(run_seed: int, experiment: int) -> int:
    """Experiment i's game seed, drawn from the run seed (runs with other seeds do not overlap)."""
    state = np.random.SeedSequence([run_seed, experiment]).generate_state(1)
    return int(state[0] >> 1)  # 31 bits: a plain non-negative int


def chain_label(chain: str, catch_by: str) -> str:
    """The chain method of a game, from its chain strategy and catch_by."""
    return "random" if chain == "random" else f"{chain}-{catch_by}"


def is_escapee_plugin(name: str) -> bool:
    return strategy_name_problem("escapee", name, ESCAPEE_STRATEGIES) is None


def chain_method(method: str) -> tuple[str, str]:
    """(chain strategy, catch_by) of a chain method: the paper's five, or a plugin's
    NAME-ends / NAME-any."""
    if method in CHAIN_METHODS:
        return CHAIN_METHODS[method]
    name, _, catch_by = method.rpartition("-")
    if (
        catch_by in CATCH_BY
        and name not in CHAIN_STRATEGIES
        and strategy_name_problem("chain", name, CHAIN_STRATEGIES) is None
    ):
        return name, catch_by
    raise ConfigError(
        f"unknown chain method {method!r}; choose from {','.join(CHAIN_METHODS)} or a "
        "plugin as NAME-ends or NAME-any"
    )


def is_chain_plugin(method: str) -> bool:
    try:
        chain_method(method)
    except ConfigError:
        return False
    return True
