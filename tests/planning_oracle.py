"""Brute-force planner: the test oracle A* is checked against on tiny libraries."""

from __future__ import annotations

from typing import Any

import numpy as np

from symjax.planning.domain import (
    PlanParams,
    PlanResult,
    blocked,
    check_start_goal,
    goal_distance,
    in_bounds,
    not_reached,
    reached,
    transitions,
)


def brute_force(
    library: Any,
    allowed: Any,
    start: Any,
    goal: Any,
    params: PlanParams,
    max_sequences: int = 2_000_000,
) -> PlanResult:
    """Reference for tests on tiny libraries: every in-bounds sequence of at most d_max steps,
    level by level; returns the cheapest one ending within epsilon of the goal (ties: fewer steps),
    else the one ending closest (ties: fewer steps). Same costs and bounds as `plan`; no budget."""
    tr = transitions(library, allowed, params)
    p0, goal = check_start_goal(start, goal, params)
    M = len(tr.cost)
    if sum(M**k for k in range(params.d_max + 1)) > max_sequences:
        raise ValueError(f"{M} choices over d_max = {params.d_max} steps is too many to enumerate")
    pos, g, rows = p0[None], np.zeros(1), np.zeros((1, 0), np.int64)
    found: tuple[float, np.ndarray, float] | None = None  # cost, rows, distance
    closest = (float(goal_distance(p0 - goal, params.goal_span)), rows[0])
    expansions = 0
    for depth in range(params.d_max + 1):
        if len(pos) == 0:  # every sequence of this length leaves the bounds
            break
        dist = goal_distance((pos - goal).T, params.goal_span)
        hit = np.flatnonzero(dist <= params.epsilon)
        if len(hit):
            j = hit[np.argmin(g[hit])]
            if found is None or g[j] < found[0]:
                found = (float(g[j]), rows[j], float(dist[j]))
        j = int(np.argmin(dist))
        if dist[j] < closest[0]:
            closest = (float(dist[j]), rows[j])
        if depth == params.d_max:
            break
        expansions += len(pos)
        succ = (pos[:, None, :] + tr.effects[None]).reshape(-1, 3)  # [N * M, 3]
        ok = in_bounds(succ, params)
        if len(params.boxes):
            ok &= ~blocked(tr, pos, params.boxes).ravel()
        parent, m = np.divmod(np.flatnonzero(ok), M)
        pos, g = succ[ok], g[parent] + tr.cost[m]
        rows = np.concatenate([rows[parent], m[:, None]], axis=1)

    chosen = found[1] if found is not None else closest[1]
    steps = [(int(tr.action[r]), int(tr.t[r])) for r in chosen]
    positions = np.cumsum(np.vstack([p0[None], tr.effects[chosen]]), axis=0)  # as A* chains
    if found is not None:
        cost, _, dist = found
        return PlanResult(
            steps, positions, True, dist, cost, expansions, reached(len(steps), dist, expansions)
        )
    dist = closest[0]
    cost = float(sum(tr.cost[chosen]))
    reason = f"no plan of at most {params.d_max} steps within the bounds reaches it"
    return PlanResult(steps, positions, False, dist, cost, expansions, not_reached(dist, reason))
