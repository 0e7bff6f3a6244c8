"""MAgent2's C++ grid engine with random actions: agent-steps per second (bench_core's yardstick).

Run by bench_core.py in a venv of its own (build/magent2, made on demand: `magent2` from
PyPI), never imported by chaincatch. The game is MAgent2's own pursuit-evasion,
adversarial_pursuit_v4 at its default size (45 x 45: 25 predators, 50 prey, 3 % walls),
driven straight through `magent2.GridWorld` as its PettingZoo wrapper drives it, minus
the wrapper's Python: per step every group's random actions, the engine's step, the
rewards, the observations (`--no-observations`: not them), and the dead cleared.
Prints one JSON object.

    build/magent2/bin/python bench/magent2_steps.py [--steps 2000] [--map-size 45]
"""

from __future__ import annotations

import argparse
import json
import time

import magent2  # type: ignore[import-not-found]
import numpy as np
from magent2.environments.adversarial_pursuit.adversarial_pursuit import (  # type: ignore[import-not-found]
    get_config,
)


def make_world(map_size: int, seed: int) -> magent2.GridWorld:
    env = magent2.GridWorld(get_config(map_size, False, seed, -0.2), map_size=map_size)
    env.reset()
    predators, prey = env.get_handles()
    env.add_walls(method="random", n=map_size * map_size * 0.03)
    env.add_agents(predators, method="random", n=map_size * map_size * 0.0125)
    env.add_agents(prey, method="random", n=map_size * map_size * 0.025)
    return env


def agent_steps_per_second(
    map_size: int, steps: int, observations: bool, seed: int
) -> dict[str, object]:
    env = make_world(map_size, seed)
    handles = env.get_handles()
    rng = np.random.default_rng(seed)
    n_actions = [env.get_action_space(h)[0] for h in handles]
    agent_steps = 0
    start, cpu = time.perf_counter(), time.process_time()
    for _ in range(steps):
        for h, n in zip(handles, n_actions, strict=True):
            alive = env.get_num(h)
            env.set_action(h, rng.integers(0, n, size=alive, dtype=np.int32))
            agent_steps += alive
        env.step()
        for h in handles:
            env.get_reward(h)
            if observations:
                env.get_observation(h)
        env.clear_dead()
    seconds = time.perf_counter() - start
    cpu = time.process_time() - cpu
    agents = sum(env.get_num(h) for h in handles)
    return {
        "engine": f"magent2 {magent2.__version__}"
        if hasattr(magent2, "__version__")
        else "magent2",
        "map_size": map_size,
        "agents_at_end": int(agents),
        "steps": steps,
        "observations": observations,
        "agent_steps_per_second": agent_steps / seconds,
        "agent_steps_per_cpu_second": agent_steps / cpu,
    }


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--map-size", type=int, default=45)
    ap.add_argument("--no-observations", action="store_true")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    print(json.dumps(agent_steps_per_second(a.map_size, a.steps, not a.no_observations, a.seed)))
