"""Decoder-in-the-loop A* for `symjax bench plan`: the library planner's plain search with the
decoder called at every expanded node."""

from __future__ import annotations

import heapq
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx

from symjax.models.bottleneck import int_to_bits
from symjax.planning.astar import closest_plan, links, path, score
from symjax.planning.domain import (
    PlanParams,
    PlanResult,
    check_start_goal,
    goal_distance,
    search_facets,
)
from symjax.planning.domain import reached as reached_message
from symjax.planning.domain import transitions as make_transitions


class DecoderEffects:
    """Position effects [K, T, 3] (m) of object symbol z_o under action symbols [K]: one jitted
    decoder call of a trained effect network per call, de-standardised as the library is.

    What the library holds for z_o, recomputed on demand: the baseline that shows what the library
    saves. `model` is an `EffectNet`; effect_mean, effect_std [7] its training standardisation."""

    def __init__(self, model, effect_mean: Any, effect_std: Any, s_o: int, s_a: int):
        graphdef, self._state = nnx.split(model)
        self._decode = jax.jit(lambda state, zo, za: nnx.merge(graphdef, state).decode(zo, za))
        self.mean, self.std = np.asarray(effect_mean), np.asarray(effect_std)
        self.s_o, self.s_a = s_o, s_a
        self._inputs: dict = {}
        self.calls = 0

    def inputs(self, z_o: int, actions: np.ndarray):
        """Decoder inputs (z_o bits [K, s_o], z_a bits [K, s_a]) on the device, built once."""
        key = (int(z_o), tuple(int(a) for a in actions))
        if key not in self._inputs:
            za = int_to_bits(jnp.asarray(np.asarray(actions, np.int32)), self.s_a)
            zo = jnp.broadcast_to(
                int_to_bits(jnp.asarray(int(z_o)), self.s_o), (len(actions), self.s_o)
            )
            self._inputs[key] = (zo, za)
        return self._inputs[key]

    def __call__(self, z_o: int, actions: np.ndarray) -> np.ndarray:
        zo, za = self.inputs(z_o, actions)
        self.calls += 1
        eff = np.asarray(self._decode(self._state, zo, za))  # waits for the result
        return (eff * self.std + self.mean)[..., :3].astype(np.float32)


def naive_plan(
    effects: DecoderEffects, z_o: int, allowed: Any, start: Any, goal: Any, params: PlanParams
) -> PlanResult:
    """`symjax.planning.plan` for object symbol z_o without a library: every expanded node calls
    `effects` on (z_o, all allowed z_a) for its successors. The search is `astar._search_numpy`
    line for line (the same order, closed set, scores and closest end; tests compare them), with
    the transitions decoded at each expansion; the root's call also gives the longest move and
    the gauge that the heuristic needs. allowed [A] bool; start, goal [3]. No obstacles."""
    if params.obstacles:
        raise ValueError("the decoder-in-the-loop planner takes no obstacles")
    mask = np.asarray(allowed)
    actions = np.flatnonzero(mask)

    def decoded():  # the transitions of the decoded rows, zeros where not allowed
        rows = effects(z_o, actions)
        lib = np.zeros((len(mask),) + rows.shape[1:], np.float32)
        lib[actions] = rows
        return make_transitions(lib, mask, params)

    tr = decoded()
    p0, goal = check_start_goal(start, goal, params)
    d0 = float(goal_distance(p0 - goal, params.goal_span))
    if d0 <= params.epsilon:
        msg = "start already within epsilon of the goal: empty plan"
        return PlanResult([], p0[None], True, d0, 0.0, 0, msg)
    facets = search_facets(tr, p0, goal, params)
    per_cell = 1.0 / params.grid
    nodes: list[tuple] = []  # the expanded: position, g, depth, parent expansion, row
    queued: list[tuple[np.ndarray, np.ndarray]] = []  # per expansion: kept rows by (f, row), f
    heap: list[tuple[float, int, int]] = [(-np.inf, -1, 0)]
    closed: dict[tuple, list[tuple[int, float, float]]] = {}
    best, generated, budget_spent = (d0, 0, -1, -1), 0, False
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
                msg = reached_message(len(steps), dist, len(nodes))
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
        # the model at this node: the same rows as the root's (the effects do not depend on p)
        fa, dist = score(decoded(), params, goal, facets, p, g, d)
        generated += int(np.isfinite(dist).sum())
        k = int(np.argmin(dist))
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
