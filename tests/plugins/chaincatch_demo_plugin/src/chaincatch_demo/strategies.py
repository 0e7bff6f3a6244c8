"""Two strategies written only against chaincatch.agent.api: they play as the built-in
naive escapee and tagging chain do, so their games equal the built-in ones."""

from __future__ import annotations

import numpy as np

from chaincatch.agent import api


def naive_terms(c: api.Candidates) -> api.Terms:
    maxconstant = np.full(c.shape, c.state.params.maxconstant)
    return api.Terms({"maxconstant": maxconstant, "away": -api.catcher_distance(c)})


def tagging(c: api.Candidates) -> np.ndarray:
    return api.tagging(c)
