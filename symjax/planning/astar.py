"""A* over an effect library with partial action executions: the plain search (numpy + heapq, one
node at a time), the specification that the numba kernel of `compiled.py` runs fast."""

from __future__ import annotations

import heapq
from typing import Any

import numpy as np

from symjax.planning.domain import (
    PlanParams,
    PlanResult,
    Transitions,
    blocked,
    cheapest_per_cell,
    check_start_goal,
    execute_prediction,
    goal_distance,
    in_bounds,
    not_reached,
    reached,
    search_facets,
    transitions,
)

__all__ = ["ENGINES", "PlanParams", "PlanResult", "execute_prediction", "plan", "resolve_engine"]

_BEAM = 32  # nodes per depth of the closest-end search run when the goal is not reached
_SLACK = 1e-9  # round-off allowed when counting the steps still needed, never in the goal test
_TIE = 1e-12  # f = g + h + _TIE * h: among equal f the node nearer the goal first (one sort key)

ENGINES = ("auto", "numpy", "numba")
""""numpy" runs the plain search below, "numba" the kernel of `symjax.planning.compiled` (the
same plans, node for node, about 20 times faster; tests compare the two), "auto" the kernel
where numba is importable."""


def plan(
    library: Any,
    allowed: Any,
    start: Any,
    goal: Any,
    params: PlanParams,
    engine: str = "auto",
) -> PlanResult:
    """Cheapest plan `[(z_a, t), ...]` of at most d_max steps taking the object from start [3] to
    within epsilon of goal [3] (of its segment, `goal_span`), by A* over library [A, T, 3]
    restricted to allowed [A]; engine: one of ENGINES.

    A node is a predicted position; its successors are p + library[z_a, t-1] for every allowed
    z_a and min_t <= t <= T (the rows of `domain.transitions`), pruned to the bounds and to
    moves whose predicted path stays out of the obstacles. A step costs ||Δp|| + action_cost, plus
    its action's `action_penalty` where one is given (>= 0, so the heuristic below still holds).

    Heuristic: with gap = max(0, ||p - goal|| - epsilon) and L the longest move, h(p) = gap +
    action_cost * n(p), n(p) = ceil(gap / L) (0 when gap = 0): any path into the goal region
    travels at least gap in at least n(p) steps, each costing its length plus action_cost, and
    one step of length l <= L changes gap by at most l and n by at most 1, so h is admissible
    and consistent. The heuristic is the larger of that and the gauge bound of
    `domain.search_facets` (also admissible and consistent), which sees that moves pointing the
    wrong way cost detours. A successor whose n exceeds the steps left under d_max is dropped.

    Order: the open node of lowest f = g + h + _TIE * h is popped first; ties go to the node
    whose parent was expanded first, then to the lower transitions row. A popped node inside the
    goal region is the plan (f never decreases, so it is optimal). Nodes at depth d_max are
    goal-tested, never expanded.

    Closed set: grid cell rint(p * (1 / grid)) -> the (depth, g, f) of its expansions. A popped node
    is skipped when its cell was expanded at a depth <= its own with no larger g or no larger f:
    were the cell's points one position, that expansion would dominate it. The depth matters
    under d_max: a cell reached first cheaply but deep is expanded again when reached shallower.
    Points of a cell count as one, so plans are optimal up to the grid.

    Budget: at most max_expansions expansions. If no plan reaches the goal, the result
    (reached=False, the reason in `message`) is the end closest to the goal (ties: fewer steps)
    among the successors A* generated and those of a beam search (`closest_plan`)."""
    tr = transitions(library, allowed, params)
    p0, goal = check_start_goal(start, goal, params)
    return search(tr, p0, goal, params, engine)


def search(
    tr: Transitions, p0: np.ndarray, goal: np.ndarray, params: PlanParams, engine: str = "auto"
) -> PlanResult:
    """The A* of `plan` from p0 [3] to goal [3] (both checked) over the rows of `tr`."""
    use = resolve_engine(engine)
    d0 = float(goal_distance(p0 - goal, params.goal_span))
    if d0 <= params.epsilon:
        msg = "start already within epsilon of the goal: empty plan"
        return PlanResult([], p0[None], True, d0, 0.0, 0, msg)
    run = _search_compiled if use == "numba" else _search_numpy
    return run(tr, p0, goal, params, d0)


def resolve_engine(engine: str) -> str:
    """The search that `engine` (one of ENGINES) runs, "numpy" or "numba": "auto" is numba
    where numba is importable. ValueError for an unknown engine; ImportError for numba asked for
    and not installed."""
    if engine not in ENGINES:
        raise ValueError(f"unknown planner engine {engine!r}: choose one of {', '.join(ENGINES)}")
    if engine == "numpy":
        return "numpy"
    try:
        import symjax.planning.compiled  # noqa: F401  (numba: an optional speed-up)
    except ImportError:  # e.g. a GPU machine carrying only the training wheels
        if engine == "numba":
            raise
        return "numpy"
    return "numba"


def score(
    tr: Transitions, params: PlanParams, goal: np.ndarray, facets: tuple, p: np.ndarray, g: float,
    depth: int,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """f [M] of the successors p + tr.effects of node p [3] (cost g, at depth), inf for those
    dropped, and their distance [M] to the goal, inf for those out of the bounds or through an
    obstacle; facets: the search's (fac [K, 3], fac_eps [K]) of `domain.search_facets`. The
    arithmetic, operation for operation, of the kernel's `_successor_f`."""
    x = p + tr.effects  # [M, 3]
    dist = goal_distance((x - goal).T, params.goal_span)
    inside = in_bounds(x, params)
    if params.obstacles:
        inside &= ~blocked(tr, p[None], params.boxes)[0]
    gap = np.maximum(0.0, dist - params.epsilon)
    ratio = gap * (1.0 / tr.max_step if tr.max_step > 0 else 1.0) - _SLACK
    need = np.where(gap > 0, np.maximum(1.0, np.ceil(ratio)), 0.0)
    fac, fac_eps = facets
    at = _dot(fac, (goal - p)[:, None])[:, 0] - fac_eps  # [K]
    gauge = (at[:, None] - _dot(fac, tr.effects.T)).max(axis=0, initial=0.0)
    h = np.maximum(gap + params.action_cost * need, gauge)
    left = params.d_max - depth - 1
    keep = inside & ((gap <= 0) | ((left > 0) & (tr.max_step > 0) & (ratio <= left)))
    f = np.where(keep, (g + tr.cost) + h + _TIE * h, np.inf)
    return f, np.where(inside, dist, np.inf)


def _search_numpy(
    tr: Transitions, p0: np.ndarray, goal: np.ndarray, params: PlanParams, d0: float
) -> PlanResult:
    """`search` from p0 at distance d0 > epsilon: plain A*, one node at a time. An expansion's
    kept successors enter the open list sorted by (f, row), the heap holding each expansion's
    next one as (f, expansion, index): the order of pushing them all, at a push per pop."""
    facets = search_facets(tr, p0, goal, params)
    per_cell = 1.0 / params.grid
    nodes: list[tuple] = []  # the expanded: position, g, depth, parent expansion, row
    queued: list[tuple[np.ndarray, np.ndarray]] = []  # per expansion: kept rows by (f, row), f
    heap: list[tuple[float, int, int]] = [(-np.inf, -1, 0)]  # the start, expansion -1
    closed: dict[tuple, list[tuple[int, float, float]]] = {}
    best = (d0, 0, -1, -1)  # the closest successor: distance, depth, expansion, row
    generated, budget_spent = 0, False
    while heap:
        f, src, j = heapq.heappop(heap)
        if src < 0:
            p, g, d, m = p0, 0.0, 0, -1
        else:
            rows, fs = queued[src]
            if j + 1 < len(rows):
                heapq.heappush(heap, (fs[j + 1], src, j + 1))
            m = int(rows[j])
            q, gq, dq = nodes[src][:3]
            p, g, d = q + tr.effects[m], gq + tr.cost[m], dq + 1
            dist = float(goal_distance(p - goal, params.goal_span))
            if dist <= params.epsilon:
                steps, positions = path(tr, *links(nodes), p0, src, m)
                msg = reached(len(steps), dist, len(nodes))
                return PlanResult(steps, positions, True, dist, float(g), len(nodes), msg)
        if d >= params.d_max:
            continue
        cell = tuple(np.rint(p * per_cell).astype(np.int64).tolist())
        if any(dd <= d and (gg <= g or ff <= f) for dd, gg, ff in closed.get(cell, ())):
            continue
        if len(nodes) >= params.max_expansions:
            budget_spent = True
            break
        closed.setdefault(cell, []).append((d, g, f))
        e = len(nodes)
        nodes.append((p, g, d, src, m))
        fa, dist = score(tr, params, goal, facets, p, g, d)
        generated += int(np.isfinite(dist).sum())
        k = int(np.argmin(dist))  # the first of the closest, as the kernel takes it
        if (dist[k], d + 1) < best[:2]:
            best = (float(dist[k]), d + 1, e, k)
        kept = np.flatnonzero(np.isfinite(fa))
        order = kept[np.argsort(fa[kept], kind="stable")]
        queued.append((order, fa[order]))
        if len(order):
            heapq.heappush(heap, (fa[order[0]], e, 0))
    return closest_plan(
        tr, p0, goal, params, best, *links(nodes), len(nodes), generated, budget_spent
    )


def _search_compiled(
    tr: Transitions, p0: np.ndarray, goal: np.ndarray, params: PlanParams, d0: float
) -> PlanResult:
    """`search` by the kernel `compiled.astar_table` (d0, the start's distance, it computes)."""
    from symjax.planning.compiled import astar_table  # numba: an optional speed-up

    fac, fac_eps = search_facets(tr, p0, goal, params)
    sc = np.array([params.epsilon, params.goal_span, params.action_cost, tr.max_step, _SLACK,
                   _TIE, params.grid], np.float64)  # fmt: skip
    found, parent, row, g, dist, best, expansions, generated, budget_spent = astar_table(
        tr.effects, tr.cost, p0, goal, params.low, params.high, sc, params.d_max,
        params.max_expansions, fac, fac_eps, tr.paths, tr.action, tr.t, params.boxes,
    )  # fmt: skip
    if found[0] >= 0:
        steps, positions = path(tr, parent, row, p0, int(found[0]), int(found[1]))
        msg = reached(len(steps), float(dist), expansions)
        return PlanResult(steps, positions, True, float(dist), float(g), expansions, msg)
    best = (float(best[0]), int(best[1]), int(best[2]), int(best[3]))
    return closest_plan(
        tr, p0, goal, params, best, parent, row, expansions, generated, bool(budget_spent)
    )


def closest_plan(
    tr: Transitions,
    p0: np.ndarray,
    goal: np.ndarray,
    params: PlanParams,
    best: tuple[float, int, int, int],
    node_parent: Any,
    node_row: Any,
    expansions: int,
    generated: int,
    budget_spent: bool,
) -> PlanResult:
    """The result of a search that reached no goal: the closest end among A*'s best (distance,
    depth, expanded parent, row; `_rows`) and the beam's, and why none reached it. A* drops
    nodes that cannot reach the goal region, but they may still get closer to it: the beam keeps
    the `_BEAM` cells nearest the goal per depth, paid from what is left of the budget
    (expansions <= max_expansions)."""
    dist, depth = best[:2]
    rows = _rows(node_parent, node_row, best[2], best[3])
    width = min(_BEAM, (params.max_expansions - expansions) // max(1, params.d_max))
    if generated and width:
        beam_dist, beam_rows, beam_expansions = _closest_by_beam(tr, p0, goal, params, width)
        expansions += beam_expansions
        if (beam_dist, len(beam_rows)) < (dist, depth):
            dist, rows = beam_dist, beam_rows
    if budget_spent:
        reason = f"budget of {params.max_expansions} expansions spent"
    elif params.d_max == 0:
        reason = "d_max = 0 allows no action"
    elif generated == 0:
        reason = "every allowed action leaves the planning bounds " + (
            "or enters an obstacle" if len(params.boxes) else "from the start"
        )
    else:
        reason = (
            f"no plan of at most {params.d_max} steps within the bounds gets within "
            f"{100 * params.epsilon:.1f} cm"
        )
        if not in_bounds(goal, params):
            reason += "; the goal lies outside the planning bounds"
    steps = [(int(tr.action[r]), int(tr.t[r])) for r in rows]
    positions, cost = _chain(p0, tr.effects[rows]), float(sum(tr.cost[rows]))
    return PlanResult(steps, positions, False, dist, cost, expansions, not_reached(dist, reason))


def _closest_by_beam(
    tr: Transitions, p0: np.ndarray, goal: np.ndarray, params: PlanParams, width: int
) -> tuple[float, list[int], int]:
    """The in-bounds end nearest goal [3] found by keeping, at each depth up to d_max, the `width`
    grid cells nearest the goal. Returns its distance, transitions rows and the expansions spent."""
    M = len(tr.cost)
    pos, rows = p0[None], np.zeros((1, 0), np.int64)
    best: tuple[float, list[int]] = (float(goal_distance(p0 - goal, params.goal_span)), [])
    expansions = 0
    for _ in range(params.d_max):
        expansions += len(pos)
        succ = (pos[:, None, :] + tr.effects[None]).reshape(-1, 3)  # [n * M, 3]
        ok = in_bounds(succ, params)
        if len(params.boxes):
            ok &= ~blocked(tr, pos, params.boxes).ravel()
        ok = np.flatnonzero(ok)
        if len(ok) == 0:
            break
        parent, m = np.divmod(ok, M)
        succ = succ[ok]
        dist = goal_distance((succ - goal).T, params.goal_span)
        keep = cheapest_per_cell(np.round(succ / params.grid).astype(np.int64).T, dist)
        keep = keep[np.argsort(dist[keep], kind="stable")[:width]]
        pos, rows = succ[keep], np.concatenate([rows[parent[keep]], m[keep, None]], axis=1)
        if dist[keep[0]] < best[0]:
            best = (float(dist[keep[0]]), rows[0].tolist())
    return best[0], best[1], expansions


def _dot(fac: np.ndarray, v: np.ndarray) -> np.ndarray:
    """fac [K, 3] · v [3, n] -> [K, n], in the order of operations the compiled kernel uses."""
    return fac[:, :1] * v[0] + fac[:, 1:2] * v[1] + fac[:, 2:3] * v[2]


def links(nodes: list[tuple]) -> tuple[list[int], list[int]]:
    """The parent expansion and row of each expanded node (position, g, depth, parent, row)."""
    return [n[3] for n in nodes], [n[4] for n in nodes]


def _rows(node_parent: Any, node_m: Any, parent: int, row: int) -> list[int]:
    """Transitions rows from the root to the node made by `row` from expanded node `parent`;
    node_parent, node_m: the expanded nodes' parent and row (lists, or the kernel's arrays)."""
    rows = [] if row < 0 else [row]
    while parent >= 0 and node_m[parent] >= 0:
        rows.append(int(node_m[parent]))
        parent = node_parent[parent]
    return rows[::-1]


def path(
    tr: Transitions, node_parent: Any, node_m: Any, p0: np.ndarray, parent: int, row: int
) -> tuple[list[tuple[int, int]], np.ndarray]:
    """Steps [(z_a, t)] and positions [k+1, 3] from p0 [3] of the node `_rows` names."""
    rows = _rows(node_parent, node_m, parent, row)
    return [(int(tr.action[r]), int(tr.t[r])) for r in rows], _chain(p0, tr.effects[rows])


def _chain(p0: np.ndarray, effects: np.ndarray) -> np.ndarray:
    """Positions [k+1, 3] from p0 [3] adding effects [k, 3] one at a time (as the search does)."""
    return np.cumsum(np.vstack([p0[None], effects]), axis=0)  # sequential, in row order
