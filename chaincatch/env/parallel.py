"""Chain Catch as a PettingZoo `ParallelEnv` (the `rl` extra: `pip install chaincatch[rl]`).

The environment is the game of `simulate`, cycle for cycle: the same rules
(`coordinator/rules.py`), the same start from the seed, and the robots it does not hand to
the learner moved by the game's own strategies (built-ins or plugins). Which robots the
learner moves is `controlled`:

- `"escapees"` (default): every escapee, while it is one; a caught escapee's episode ends
  (terminated) and the chain's strategy moves it from then on;
- `"all"`: every robot, from start to game over;
- a list of robot names: those robots, from start to game over.

**Agents** are the robots' names (`robot-0` ... `robot-{n-1}`; robot-0 is the catcher).
**Actions**: `Discrete(9)`: 0..7 are the 8 moves in the order of `MOVES` (east, north-east,
north, north-west, west, south-west, south, south-east, as (dx, dy) = (1, 0), (1, 1),
(0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)), 8 is staying. A move into a wall or
an occupied cell is refused by the rules (the robot stays, `info["refused"]` is true).
**Observations**: an int64 array of shape (n, 3), the same for every agent but its first row:
row 0 is the agent itself, rows 1..n-1 the other robots in id order; each row is
(x, y, role) with role 0 catcher, 1 escapee, 2 chain; x, y in 0..max(width, height) - 1.
**Rewards** (each with its reasons in `info["reasons"]`, a dict reason -> amount):

- an escapee: `+survived` (0.01) every cycle it is still free after the moves; `caught`
  (-1.0) in the cycle it is caught;
- a pursuer (catcher or chain member): `catch` (+1.0) for every catch of the cycle (the
  whole chain shares it), `rejected` (-0.1) for every rejected catch, `time` (-0.01)
  every cycle.

`terminated` is true when the agent's episode ends in the game (an escapee caught, or
every robot once no escapee is left); `truncated` is true for all at `max_steps`.
`reset(seed=s)` plays the game of `simulate --seed s`; `reset()` without a seed plays
the next seed after the last one. `env.state` is the game's `GameState`, and
`env.result()` the result object `simulate --json` prints.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import replace
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from chaincatch.agent.strategies import decide
from chaincatch.coordinator.engine import Record, result_object, start_game
from chaincatch.coordinator.rules import Cycle, apply_cycle
from chaincatch.protocol.params import Params, make_params
from chaincatch.protocol.state import ESCAPEE, MOVES, GameState

STAY_ACTION = 8
SURVIVED, CAUGHT = 0.01, -1.0
CATCH, REJECTED, TIME = 1.0, -0.1, -0.01


def parallel_env(controlled: str | Sequence[str] = "escapees", **game: Any) -> ChainCatchEnv:
    """A Chain Catch `ParallelEnv`; `game` takes the game options of `simulate`
    (`agents`, `escapee`, `chain`, `catch_by`, `seed`, `max_steps`, `literal`, ...)."""
    literal = bool(game.pop("literal", False))
    return ChainCatchEnv(make_params(literal=literal, **game), controlled)


class ChainCatchEnv(ParallelEnv):  # type: ignore[misc]
    metadata: ClassVar[dict[str, Any]] = {"name": "chaincatch_v0", "render_modes": []}

    def __init__(self, params: Params, controlled: str | Sequence[str] = "escapees") -> None:
        self.params = params
        self.controlled = controlled
        self.render_mode = None
        self._seed = params.seed
        self._resets = 0
        self.state = start_game(params)
        self.names = list(self.state.names)
        self.possible_agents = self._chosen(self.state)
        self.agents: list[str] = []
        self.record = Record()

    def _chosen(self, state: GameState) -> list[str]:
        if self.controlled == "escapees":
            return [self.names[i] for i in state.escapees]
        if self.controlled == "all":
            return list(self.names)
        if isinstance(self.controlled, str):
            raise ValueError(
                f"controlled must be 'escapees', 'all' or a list of robot names "
                f"(got {self.controlled!r})"
            )
        unknown = [n for n in self.controlled if n not in self.names]
        if unknown:
            raise ValueError(f"unknown robots {unknown}; the robots are {self.names}")
        return list(self.controlled)

    @functools.cache  # noqa: B019 - one space object per agent, as PettingZoo asks
    def observation_space(self, agent: str) -> spaces.Box:
        high = max(self.params.width, self.params.height) - 1
        return spaces.Box(0, high, shape=(self.params.agents, 3), dtype=np.int64)

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Discrete:
        return spaces.Discrete(9)

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        if seed is not None:
            self._seed = int(seed)
        elif self._resets:
            self._seed += 1
        self._resets += 1
        self.state = start_game(replace_seed(self.params, self._seed))
        self.record = Record()
        self.agents = list(self.possible_agents)
        return self._observe(self.agents), {a: {"reasons": {}} for a in self.agents}

    def step(
        self, actions: dict[str, int]
    ) -> tuple[
        dict[str, np.ndarray],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        live = list(self.agents)
        targets = self._targets(actions)
        cycle = apply_cycle(self.state, targets)
        self.record.add(cycle)
        self.state = cycle.state
        rewards, reasons = self._rewards(live, cycle)
        over = self.state.escapees.size == 0
        truncated = not over and self.state.step >= self.params.max_steps
        ids = {n: i for i, n in enumerate(self.names)}
        caught = {c.caught for c in cycle.catches}
        terminations = {
            a: over or (self.controlled == "escapees" and ids[a] in caught) for a in live
        }
        truncations = dict.fromkeys(live, truncated)
        refused = set(cycle.refused)
        infos = {a: {"reasons": reasons[a], "refused": ids[a] in refused} for a in live}
        self.agents = [a for a in live if not (terminations[a] or truncations[a])]
        return self._observe(live), rewards, terminations, truncations, infos

    def _targets(self, actions: dict[str, int]) -> np.ndarray:
        """Every robot's cell: the learner's actions for its agents, the game's own
        strategies for the rest (they decide from the same snapshot, as in simulate)."""
        s = self.state
        ids = {n: i for i, n in enumerate(self.names)}
        mine = np.array(sorted(ids[a] for a in self.agents), dtype=np.int64)
        targets = s.positions.copy()
        others = np.setdiff1d(np.arange(s.n), mine)
        if others.size:
            targets[others] = decide(s, others)
        for agent in self.agents:
            action = int(actions.get(agent, STAY_ACTION))
            if not 0 <= action <= STAY_ACTION:
                raise ValueError(f"action of {agent} must be 0..8 (got {action})")
            targets[ids[agent]] = s.positions[ids[agent]] + MOVES[action]
        return targets

    def _rewards(
        self, live: list[str], cycle: Cycle
    ) -> tuple[dict[str, float], dict[str, dict[str, float]]]:
        ids = {n: i for i, n in enumerate(self.names)}
        caught = {c.caught for c in cycle.catches}
        roles = cycle.state.roles
        reasons: dict[str, dict[str, float]] = {}
        for agent in live:
            i = ids[agent]
            if i in caught:
                reasons[agent] = {"caught": CAUGHT}
            elif roles[i] == ESCAPEE:
                reasons[agent] = {"survived": SURVIVED}
            else:
                found = {"time": TIME}
                if cycle.catches:
                    found["catch"] = CATCH * len(cycle.catches)
                if cycle.rejected:
                    found["rejected"] = REJECTED * len(cycle.rejected)
                reasons[agent] = found
        return {a: float(sum(r.values())) for a, r in reasons.items()}, reasons

    def _observe(self, agents: list[str]) -> dict[str, np.ndarray]:
        s = self.state
        table = np.column_stack([s.positions, s.roles.astype(np.int64)])
        ids = {n: i for i, n in enumerate(self.names)}
        out = {}
        for agent in agents:
            i = ids[agent]
            out[agent] = np.concatenate([table[i : i + 1], table[:i], table[i + 1 :]])
        return out

    def result(self) -> dict[str, Any]:
        """The result object of the game so far (that of `simulate --json` once it is over)."""
        return result_object(self.state, self.record)

    def close(self) -> None:
        pass


def replace_seed(p: Params, seed: int) -> Params:
    return replace(p, seed=seed)


__all__ = ["ChainCatchEnv", "parallel_env"]
