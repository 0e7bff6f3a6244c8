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

**Refused** (nothing of the game changes): `step` before `reset` (PettingZoo's own
`AssertionError`, "reset() needs to be called before step.") or after every agent's
episode ended (AssertionError: reset first); an action for a name that is not a robot,
for a robot the environment does not control (the catcher, with the default
`controlled`) or for an agent whose episode ended (ValueError); an action that is not an
integer of `Discrete(9)`: 3.5, "3", True and 9 are refused (ValueError), an int or a numpy
integer (scalar or 0-d array) is taken. An agent of `env.agents` without an action stays.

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
from pettingzoo.utils.env_logger import EnvLogger

from chaincatch import compiled
from chaincatch.agent.strategies import decide
from chaincatch.coordinator.engine import Record, result_object, start_game
from chaincatch.coordinator.rules import Cycle, apply_cycle
from chaincatch.protocol.params import Params, make_params
from chaincatch.protocol.state import CATCHER, CHAIN, ESCAPEE, MOVES, GameState

STAY_ACTION = 8
ROLE_WORDS = {CATCHER: "the catcher", ESCAPEE: "an escapee", CHAIN: "a chain member"}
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
        compiled.always()  # episode after episode: numba's start-up paid once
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
        self._reset_once = False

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
        self._reset_once = True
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
        moves = self._checked_actions(actions)
        live = list(self.agents)
        targets = self._targets(moves)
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

    def _checked_actions(self, actions: dict[str, Any]) -> dict[str, int]:
        """Each agent's action as an int 0..8; an error, before anything moves, for a step
        the game cannot take."""
        if not self._reset_once:
            EnvLogger.error_step_before_reset()
        if not self.agents:
            raise AssertionError(
                "step() called after every agent's episode ended (the game is over); "
                "call reset() first"
            )
        if not isinstance(actions, dict):
            raise TypeError(
                f"step() takes a dict of agent -> action (got {type(actions).__name__})"
            )
        return {agent: self._checked_action(agent, action) for agent, action in actions.items()}

    def _checked_action(self, agent: Any, action: Any) -> int:
        if agent not in self.agents:
            raise ValueError(self._not_an_agent(agent))
        if isinstance(action, np.ndarray) and action.shape == ():
            action = action[()]
        rule = f"give an integer from 0 to {STAY_ACTION} ({STAY_ACTION}: stay)"
        if isinstance(action, bool | np.bool_) or not isinstance(action, int | np.integer):
            raise ValueError(
                f"the action of {agent} is {action!r} ({type(action).__name__}), not in its "
                f"action space Discrete({STAY_ACTION + 1}): {rule}"
            )
        if not 0 <= action <= STAY_ACTION:
            raise ValueError(
                f"the action of {agent} is {int(action)}, not in its action space "
                f"Discrete({STAY_ACTION + 1}): {rule}"
            )
        return int(action)

    def _not_an_agent(self, agent: Any) -> str:
        """Why `agent` may not be given an action now."""
        if agent in self.possible_agents:
            return (
                f"{agent}'s episode has ended (terminated or truncated): it is no longer in "
                "env.agents; give actions to env.agents only"
            )
        if agent in self.names:
            role = ROLE_WORDS[int(self.state.roles[self.names.index(agent)])]
            return (
                f"{agent} is {role} that this environment does not control "
                f"(controlled={self.controlled!r}): the game's own strategies move it; "
                "give controlled='all' or a list of robot names to move it"
            )
        return f"{agent!r} is not an agent of this environment; its agents are {self.agents}"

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
            action = actions.get(agent, STAY_ACTION)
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
