"""The rules of Chain Catch (docs/rules.md §1, decisions D1–D6 and D10): one cycle, from one
snapshot.

`apply_cycle(state, targets)` takes the cell every agent chose from `state` and returns the
next state with the cycle's events: conflicts resolved by a seeded priority (rules.md, D4),
catches by the ends or by any member, chain validity with its slack, the ends rule and join
grace (rules.md, D5), rejected catches, where a caught escapee joins (rules.md, D6), and the
leader and its target for the next cycle (rules.md, D10). Pure: no clock, no I/O, no global
random.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from types import ModuleType

import numpy as np

from chaincatch import compiled
from chaincatch.protocol.geometry import (
    BRUTE_FORCE_PAIRS,
    mix,
    mix_head,
    nearest,
    pairs_within,
    sqdist,
)
from chaincatch.protocol.params import Params, per_params
from chaincatch.protocol.state import CATCHER, CHAIN, ESCAPEE, NO_AGENT, GameState, is_wall

CONFLICT_SALT = 0xC0F1  # the hash stream of the per-cycle conflict priority (rules.md, D4)
BROKEN_LINK, ENDS_MEET = "broken-link", "ends-meet"


@dataclass(frozen=True)
class Catch:
    step: int
    by: int
    caught: int

    def to_dict(self) -> dict[str, int]:
        return {"step": self.step, "by": self.by, "caught": self.caught}


@dataclass(frozen=True)
class RejectedCatch:
    step: int
    by: int
    caught: int
    reason: str

    def to_dict(self) -> dict[str, int | str]:
        return {"step": self.step, "by": self.by, "caught": self.caught, "reason": self.reason}


@dataclass(frozen=True)
class Cycle:
    """What one cycle did: the state after it and its events."""

    state: GameState
    catches: tuple[Catch, ...] = ()
    rejected: tuple[RejectedCatch, ...] = ()
    missed: tuple[int, ...] = ()
    refused: tuple[int, ...] = ()  # agents whose chosen cell was illegal (they stayed)


# --- moves (rules.md, D3, D4) ----------------------------------------------------------------


def legal_targets(state: GameState, targets: np.ndarray) -> np.ndarray:
    """Which targets are legal: one cell away (or staying), no wall, free at the snapshot."""
    here = state.positions
    step = np.abs(targets - here).max(axis=1)
    stay = step == 0
    x, y = targets[:, 0], targets[:, 1]
    inside = ~is_wall(state.params, x, y)
    free = np.zeros(state.n, dtype=bool)
    free[inside] = ~state.blocked_grid[x[inside], y[inside]]
    legal: np.ndarray = stay | ((step == 1) & free)
    return legal


def resolve_conflicts(state: GameState, targets: np.ndarray) -> np.ndarray:
    """rules.md, D4: where several agents chose one cell, the one with the lowest priority
    draw wins.

    The priority of every agent is a hash of (game seed, cycle, id): a fresh, seeded
    permutation each cycle. The others stay; no one can choose a cell occupied at the
    snapshot, so the winners never collide with those who stay.
    """
    here = state.positions
    movers = np.flatnonzero((targets[:, 0] != here[:, 0]) | (targets[:, 1] != here[:, 1]))
    final = here.copy()
    if movers.size == 0:
        return final
    p = state.params
    priority = mix(p.seed, state.step + 1, movers, CONFLICT_SALT, 1)[:, 0]
    key = targets[movers, 0] * p.height + targets[movers, 1]
    order = np.lexsort((priority, key))
    first = np.ones(order.size, dtype=bool)
    first[1:] = key[order][1:] != key[order][:-1]
    winners = movers[order[first]]
    final[winners] = targets[winners]
    return final


# --- the chain (rules.md, D5) ----------------------------------------------------------------


def links_of(chain: tuple[int, ...]) -> list[tuple[int, int]]:
    return [link_key(a, b) for a, b in itertools.pairwise(chain)]


def link_key(a: int, b: int) -> tuple[int, int]:
    return (a, b) if a < b else (b, a)


def judge_chain(
    p: Params, positions: np.ndarray, chain: tuple[int, ...], grace: frozenset[tuple[int, int]]
) -> tuple[str | None, frozenset[tuple[int, int]]]:
    """The chain's fault (None, "broken-link" or "ends-meet") and the links still in grace.

    A link in grace is not judged until it first lies within the band; then its grace ends.
    """
    if len(chain) < 2:
        return None, grace
    ids = np.asarray(chain, dtype=np.int64)
    d2 = sqdist(positions[ids[:-1]], positions[ids[1:]])
    lo, hi = p.link_band()
    out = np.flatnonzero((d2 < lo) | (d2 > hi)).tolist()
    ends_d2 = int(sqdist(positions[ids[0]], positions[ids[-1]])) if len(chain) >= 3 else -1
    return chain_fault(p, chain, grace, out, ends_d2)


def chain_fault(
    p: Params,
    chain: tuple[int, ...],
    grace: frozenset[tuple[int, int]],
    out: list[int],
    ends_d2: int,
) -> tuple[str | None, frozenset[tuple[int, int]]]:
    """`judge_chain` from the links out of the band (by index: chain[i] to chain[i + 1])
    and the squared distance of the ends (-1 for a chain of two)."""
    if len(chain) < 2:
        return None, grace
    out_links = [link_key(chain[i], chain[i + 1]) for i in out]
    still = frozenset(link for link in out_links if link in grace)
    if len(still) < len(out_links):  # a link out of the band and not in grace
        return BROKEN_LINK, still
    if ends_d2 >= 0 and ends_d2 <= p.ends_apart**2:
        return ENDS_MEET, still
    return None, still


# --- catches (rules.md, D5, D6) ----------------------------------------------------------------


def catching_members(p: Params, roles: np.ndarray, chain: tuple[int, ...]) -> np.ndarray:
    """Who may catch, ascending ids: the lone catcher, then the two ends (case 1) or every
    member (case 2)."""
    if not chain:
        return np.flatnonzero(roles == CATCHER)
    if p.catch_by == "ends":
        return np.array(sorted({chain[0], chain[-1]}), dtype=np.int64)
    return np.sort(np.asarray(chain, dtype=np.int64))


def find_catches(
    p: Params, positions: np.ndarray, roles: np.ndarray, chain: tuple[int, ...]
) -> list[tuple[int, int]]:
    """(by, caught) for every escapee within D of a catching member, in caught-id order.

    By the nearest catching member (ties: lowest id), compared in squared integers.
    """
    escapees = np.flatnonzero(roles == ESCAPEE)
    hunters = catching_members(p, roles, chain)
    if escapees.size * hunters.size > BRUTE_FORCE_PAIRS:  # only escapees near a hunter
        i, _ = pairs_within(positions[escapees], positions[hunters], float(p.diameter))
        escapees = np.unique(escapees[i])
    if escapees.size == 0:
        return []
    by, d2 = nearest(positions[escapees], positions[hunters], hunters, ids_sorted=True)
    within = d2 <= p.diameter * p.diameter
    return list(zip(by[within].tolist(), escapees[within].tolist(), strict=True))


def join(
    positions: np.ndarray, chain: tuple[int, ...], catcher: int, caught: int
) -> tuple[int, ...]:
    """rules.md, D6: the first catch makes [catcher, caught]; later ones join the nearer end
    (tie: last)."""
    if not chain:
        return (catcher, caught)
    to_first = sqdist(positions[caught], positions[chain[0]])
    to_last = sqdist(positions[caught], positions[chain[-1]])
    return (caught, *chain) if to_first < to_last else (*chain, caught)


# --- the leader (rules.md, D10) ----------------------------------------------------------------


def choose_leader(
    p: Params, positions: np.ndarray, roles: np.ndarray, chain: tuple[int, ...], previous: int
) -> tuple[int, int]:
    """The leader and its target escapee, with hysteresis on the previous leader."""
    escapees = np.flatnonzero(roles == ESCAPEE)
    if escapees.size == 0:
        return NO_AGENT, NO_AGENT
    candidates = catching_members(p, roles, chain)
    targets, d2 = nearest(positions[candidates], positions[escapees], escapees, ids_sorted=True)
    return keep_leader(p, candidates, targets, d2, previous)


def keep_leader(
    p: Params, candidates: np.ndarray, targets: np.ndarray, d2: np.ndarray, previous: int
) -> tuple[int, int]:
    """The nearest candidate to its nearest escapee leads, unless the previous leader is
    within the hysteresis of it (candidates ascending: ties go to the lowest id)."""
    best = int(np.argmin(d2))
    if previous != candidates[best] and previous in candidates:
        kept = int(np.flatnonzero(candidates == previous)[0])
        if np.sqrt(d2[kept]) - np.sqrt(d2[best]) <= p.leader_hysteresis:
            best = kept
    return int(candidates[best]), int(targets[best])


# --- one cycle ----------------------------------------------------------------------


def apply_cycle(state: GameState, targets: np.ndarray, missed: tuple[int, ...] = ()) -> Cycle:
    """Apply every agent's chosen cell (`targets`, (n, 2)) to `state`: one cycle.

    The array work goes through coordinator/kernels.py where the kernels pay off
    (`compiled.kernels`), through the numpy above otherwise; both make the same cycle.
    """
    return _apply(
        state, targets, missed, compiled.kernels("chaincatch.coordinator.kernels", state.n)
    )


def apply_cycle_reference(
    state: GameState, targets: np.ndarray, missed: tuple[int, ...] = ()
) -> Cycle:
    """`apply_cycle` by the numpy functions above only: the reference the kernels match."""
    return _apply(state, targets, missed, None)


def _apply(
    state: GameState, targets: np.ndarray, missed: tuple[int, ...], k: ModuleType | None
) -> Cycle:
    p = state.params
    step = state.step + 1
    targets = np.asarray(targets, dtype=np.int64).reshape(state.n, 2)
    if k is None:
        legal = legal_targets(state, targets)
        positions = resolve_conflicts(state, np.where(legal[:, None], targets, state.positions))
        fault, grace = judge_chain(p, positions, state.chain, state.grace)
        found = find_catches(p, positions, state.roles, state.chain)
        illegal = np.flatnonzero(~legal).tolist()
        lead = (NO_AGENT, NO_AGENT)
    else:
        positions, illegal, fault, grace, found, lead = _compiled_rules(state, targets, k)
    roles = state.roles.copy()
    chain = state.chain
    catches: list[Catch] = []
    rejected: list[RejectedCatch] = []
    for by, caught in found:
        if fault is not None:
            rejected.append(RejectedCatch(step, by, caught, fault))
            continue
        new_chain = join(positions, chain, by, caught)
        if p.join_grace:
            grace = grace | (set(links_of(new_chain)) - set(links_of(chain)))  # the new link
        chain = new_chain
        roles[list(chain)] = CHAIN
        catches.append(Catch(step, by, caught))
    if k is None or catches:
        lead = _leader(p, positions, roles, chain, state.leader, k)
    after = GameState(p, step, positions, roles, chain, *lead, frozenset(grace), state.names)
    refused = tuple(i for i in illegal if i not in missed)
    return Cycle(after, tuple(catches), tuple(rejected), tuple(missed), refused)


@per_params
def _rule_params(p: Params) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's numbers of a game."""
    lo, hi = p.link_band()
    fparams = np.array([lo, hi, p.leader_hysteresis], dtype=np.float64)
    by_any = p.catch_by != "ends"
    iparams = np.array([p.width, p.height, by_any, p.diameter**2], dtype=np.int64)
    return fparams, iparams


def _compiled_rules(state: GameState, targets: np.ndarray, k: ModuleType) -> tuple[
    np.ndarray,
    list[int],
    str | None,
    frozenset[tuple[int, int]],
    list[tuple[int, int]],
    tuple[int, int],
]:  # fmt: skip
    """The moves, the ids refused, the chain's fault, the catches and, for a cycle without
    catches, the leader and its target, in one call of the rules' kernel."""
    p = state.params
    fparams, iparams = _rule_params(p)
    head = np.uint64(mix_head(p.seed, state.step + 1, CONFLICT_SALT))
    positions, illegal, out, ends_d2, by, caught, leader, target = k.rules_cycle(
        state.positions, targets, state.roles, state.chain_array, fparams, iparams, head,
        state.leader,
    )  # fmt: skip
    fault, grace = chain_fault(p, state.chain, state.grace, out.tolist(), int(ends_d2))
    found = list(zip(by.tolist(), caught.tolist(), strict=True))
    return positions, illegal.tolist(), fault, grace, found, (int(leader), int(target))


def _leader(
    p: Params,
    positions: np.ndarray,
    roles: np.ndarray,
    chain: tuple[int, ...],
    previous: int,
    k: ModuleType | None,
) -> tuple[int, int]:
    if k is None:
        return choose_leader(p, positions, roles, chain, previous)
    escapees = np.flatnonzero(roles == ESCAPEE)
    if escapees.size == 0:
        return NO_AGENT, NO_AGENT
    candidates = catching_members(p, roles, chain)
    targets, d2 = k.nearest_of(positions, candidates, escapees)
    return keep_leader(p, candidates, targets, d2, previous)
