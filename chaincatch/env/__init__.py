"""`chaincatch.env`: Chain Catch for reinforcement learning (the `rl` extra).

`parallel_env(...)` is a PettingZoo `ParallelEnv`; see `chaincatch.env.parallel` for its
agents, actions, observations and rewards, and docs/research.md for a loop over it.
"""

from __future__ import annotations

from chaincatch.env.parallel import ChainCatchEnv, parallel_env

__all__ = ["ChainCatchEnv", "parallel_env"]
