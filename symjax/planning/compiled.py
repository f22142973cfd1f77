"""The library A* of `astar.search` compiled with numba: one node at a time, table successors."""

from __future__ import annotations

import heapq

import numba as nb
import numpy as np
from numba import types

_CELL = types.UniTuple(types.int64, 3)  # a closed-set grid cell
_HEAD = 16  # successors of an expansion kept sorted for the open list; the rest only counted

# Helpers are inlined: a call that passes arrays costs an atomic refcount pair, which in the
# successor loop took most of the time.
_inline = nb.njit(cache=True, inline="always")


@_inline
def _insert(hf_: np.ndarray, hi_: np.ndarray, k: int, v: float, j: int) -> int:
    """Offer (v, j) to the ascending head hf_[:k], hi_[:k] of at most _HEAD entries (ties: the
    earlier first; when full, the largest drops out). Returns the head's new length."""
    if k == _HEAD and v >= hf_[_HEAD - 1]:
        return k
    p = k if k < _HEAD else _HEAD - 1  # insertion point, from the end
    while p > 0 and hf_[p - 1] > v:
        if p < _HEAD:
            hf_[p], hi_[p] = hf_[p - 1], hi_[p - 1]
        p -= 1
    hf_[p], hi_[p] = v, j
    return k + 1 if k < _HEAD else k


@_inline
def _in_box(boxes, b: int, x: float, y: float, z: float) -> bool:
    """Whether (x, y, z) lies in box b of boxes [B, 6] (edges included)."""
    return (
        boxes[b, 0] <= x <= boxes[b, 3]
        and boxes[b, 1] <= y <= boxes[b, 4]
        and boxes[b, 2] <= z <= boxes[b, 5]
    )


@_inline
def _clear_moves(okm, first, px, py, pz, paths, row_a, row_t, boxes):
    """okm [M] = whether row m's path (paths[row_a[m], :row_t[m]] from (px, py, pz)) stays out
    of every box [b, 6] it has been outside of (the node counts as the path's point before its
    first: a path that starts in a box may stay in it or leave, not come back); first [A] is
    scratch (the first control point that enters a box)."""
    A, T, B = paths.shape[0], paths.shape[1], boxes.shape[0]
    out0 = np.empty(B, np.bool_)
    for b in range(B):
        out0[b] = not _in_box(boxes, b, px, py, pz)
    been_out = np.empty(B, np.bool_)
    for a in range(A):
        first[a] = T
        been_out[:] = out0
        for k in range(T):
            x, y, z = px + paths[a, k, 0], py + paths[a, k, 1], pz + paths[a, k, 2]
            hit = False
            for b in range(B):
                if _in_box(boxes, b, x, y, z):
                    if been_out[b]:
                        hit = True
                        break
                else:
                    been_out[b] = True
            if hit:
                first[a] = k
                break
    for m in range(okm.shape[0]):
        okm[m] = row_t[m] <= first[row_a[m]]


@_inline
def _successor_f(
    fa, r2, hg, okm, first, px, py, pz, gi, d, ex, ey, ez, cost, low, high, goal, fac, fac_eps,
    ae, paths, row_a, row_t, boxes, sc, d_max,
):  # fmt: skip
    """f of every successor of (px, py, pz) at depth d and cost gi into fa [M] (inf where out of
    the bounds, where its path enters an obstacle or where n(p) exceeds the steps left) and its
    squared distance to the goal into r2 [M] (inf out of the bounds or through an obstacle);
    returns how many lie inside the bounds and clear of the obstacles. Vectorised by LLVM (a min
    reduction in the loop would stop that); the same arithmetic every time it runs for a node.
    okm [M] holds True without obstacles; with them it is computed here for this node. sc holds
    (epsilon, goal span, action cost, longest move, slack, tie, ...): numba inlines at most 30
    arguments."""
    eps, span, action_cost, max_step, slack, tie = sc[0], sc[1], sc[2], sc[3], sc[4], sc[5]
    M = fa.shape[0]
    K = fac.shape[0]
    if boxes.shape[0] > 0:
        _clear_moves(okm, first, px, py, pz, paths, row_a, row_t, boxes)
    left = d_max - d - 1
    can = left > 0 and max_step > 0
    per_step = 1.0 / max_step if max_step > 0 else 1.0
    if K > 0:  # the gauge bound of each successor, max(0, max_k at_k - fac_k · e_m)
        hg[:] = 0.0
        tx, ty, tz = goal[0] - px, goal[1] - py, goal[2] - pz  # to the goal
        for k in range(K):
            at = fac[k, 0] * tx + fac[k, 1] * ty + fac[k, 2] * tz - fac_eps[k]
            for m in range(M):
                hg[m] = max(hg[m], at - ae[k, m])
    n_in = 0
    # invariants as locals: loads from the arrays inside the loop could alias its stores,
    # which keeps LLVM from vectorising it
    lx, ly, lz, ux, uy, uz = low[0], low[1], low[2], high[0], high[1], high[2]
    gx, gy, gz = goal[0], goal[1], goal[2]
    for m in range(M):
        x, y, z = px + ex[m], py + ey[m], pz + ez[m]
        inside = (x >= lx) & (x <= ux) & (y >= ly) & (y <= uy) & (z >= lz) & (z <= uz) & okm[m]
        dx, dy, dz = x - gx, y - gy, max(0.0, abs(z - gz) - span)  # to the goal segment
        q = dx * dx + dy * dy + dz * dz
        gap = max(0.0, np.sqrt(q) - eps)
        ratio = gap * per_step - slack
        keep = inside & ((gap <= 0) | (can & (ratio <= left)))
        need = max(1.0, np.ceil(ratio)) if gap > 0 else 0.0
        h = max(gap + action_cost * need, hg[m])
        q = q if inside else np.inf
        r2[m] = q
        n_in += 1 if inside else 0
        fa[m] = (gi + cost[m]) + h + tie * h if keep else np.inf
    return n_in


@_inline
def _head(fa, r2, hf_, hi_, last_f: float, last_m: int):
    """The up to _HEAD successors of lowest (f, row) after (last_f, last_m) among the finite
    fa [M] into hf_, hi_ (ascending). Returns (how many, how many finite fa there are, the
    smallest r2 [M])."""
    k, kept, q_min = 0, 0, np.inf
    for m in range(fa.shape[0]):
        if r2[m] < q_min:
            q_min = r2[m]
        v = fa[m]
        if v != np.inf:
            kept += 1
            if v > last_f or (v == last_f and m > last_m):
                k = _insert(hf_, hi_, k, v, m)
    return k, kept, q_min


@nb.njit(cache=True)
def astar_table(
    eff, cost, p0, goal, low, high, sc, d_max, max_expansions, fac, fac_eps, paths, row_a,
    row_t, boxes,
):  # fmt: skip
    """A* from p0 [3] to goal [3] over successors p + eff[m] (cost[m]), node for node the plain
    search of `astar._search_numpy`: the same heuristic (the distance bound, and the gauge of
    facets fac [K, 3] with fac_eps [K], `domain.search_facets`), pruning to the steps left, goal
    test when popped, order (f, then the parent's expansion, then the row), closed set and
    budget. sc: (epsilon, goal span, action cost, longest move, slack, tie, grid).

    Successors are not made into nodes when generated (partial expansion): an expansion keeps
    only the _HEAD successors of lowest (f, row), sorted, and counts the others; the open list
    holds one entry (f, expansion) per expansion, its next successor. When an expansion's head is
    used up and it has successors left, their f are computed again (the same arithmetic,
    `_successor_f`) and the next _HEAD after the last one taken form its head. A successor's
    position, g and distance are recomputed, with the same arithmetic, when it is popped. Most
    successors are never popped, so they cost a few vectorised flops and one comparison each.
    Arrays are sized for the budget (about 300 bytes per expansion, at d_max = 4).

    Returns (goal successor as (expanded parent, row), or (-1, -1); the expanded nodes' parent
    [n] and row [n]; the goal's g and distance; (closest distance, its depth, parent, row);
    expansions; generated; budget spent). Node 0 is the start."""
    M, K = eff.shape[0], fac.shape[0]
    eps, span, per_cell = sc[0], sc[1], 1.0 / sc[6]
    ex, ey, ez = eff[:, 0].copy(), eff[:, 1].copy(), eff[:, 2].copy()
    r2, fa, hg = np.empty(M), np.empty(M), np.zeros(M)
    okm, first = np.ones(M, np.bool_), np.empty(paths.shape[0], np.int64)  # obstacle test
    ae = np.empty((K, M))  # fac_k · e_m, as astar._dot computes it
    for k in range(K):
        for m in range(M):
            ae[k, m] = fac[k, 0] * ex[m] + fac[k, 1] * ey[m] + fac[k, 2] * ez[m]
    n = max(1, max_expansions)
    pos, g = np.empty((n, 3)), np.empty(n)  # expanded nodes
    depth, parent, row = np.empty(n, np.int64), np.empty(n, np.int64), np.empty(n, np.int64)
    # the open successors of expansion e: the _HEAD of lowest (f, row), ascending, in head_f[e]
    # and head_j[e] (their rows), head_n[e] of them, the next at head_at[e]; rest[e] kept
    # successors not yet in a head
    head_f, head_j = np.empty((n, _HEAD)), np.empty((n, _HEAD), np.int64)
    head_n, head_at, rest = np.empty(n, np.int64), np.empty(n, np.int64), np.empty(n, np.int64)
    heap = [(0.0, 0)]  # the open list, (f, expansion); seeded for numba's type inference
    heap.pop()
    cells = nb.typed.Dict.empty(_CELL, types.int64)  # grid cell -> its row of closed
    # per cell, prefix-mins over depth of the g and of the f its expansions had
    closed, closed_f = np.empty((n, d_max + 1)), np.empty((n, d_max + 1))

    z0 = max(0.0, abs(p0[2] - goal[2]) - span)
    d0 = np.sqrt((p0[0] - goal[0]) ** 2 + (p0[1] - goal[1]) ** 2 + z0 * z0)
    best_dist, best_depth, best_parent, best_row = d0, 0, -1, -1
    expansions, generated = 0, 0
    found_parent, found_row, found_g, found_dist = -1, -1, 0.0, 0.0
    # A* pops the start first: expanded unless d_max = 0 or the budget is nil
    # (its f: -inf; g = 0 already closes its cell at every depth)
    i, px, py, pz, gi, fi, d, m_in = -1, p0[0], p0[1], p0[2], 0.0, -np.inf, 0, -1
    expand = d_max > 0 and max_expansions > 0
    budget_spent = d_max > 0 and max_expansions <= 0

    while expand:
        # expand (px, py, pz) at depth d, cost gi, f fi, reached from expanded node i by row m_in
        key = (np.int64(np.rint(px * per_cell)), np.int64(np.rint(py * per_cell)),
               np.int64(np.rint(pz * per_cell)))  # fmt: skip
        if key not in cells:
            c = len(cells)
            cells[key] = c
            closed[c], closed_f[c] = np.inf, np.inf
        c = cells[key]
        for k in range(d, d_max + 1):
            closed[c, k], closed_f[c, k] = min(closed[c, k], gi), min(closed_f[c, k], fi)
        e = expansions
        pos[e, 0], pos[e, 1], pos[e, 2] = px, py, pz
        g[e], depth[e], parent[e], row[e] = gi, d, i, m_in
        expansions += 1
        generated += _successor_f(
            fa, r2, hg, okm, first, px, py, pz, gi, d, ex, ey, ez, cost, low, high, goal, fac,
            fac_eps, ae, paths, row_a, row_t, boxes, sc, d_max,
        )  # fmt: skip
        # the _HEAD successors of lowest (f, row) into the expansion's head, and the closest
        k, kept, q_min = _head(fa, r2, head_f[e], head_j[e], -np.inf, -1)
        dm = np.sqrt(q_min)
        if dm < best_dist or (dm == best_dist and d + 1 < best_depth):  # the closest end: the
            for m in range(M):  # first successor at that distance, as np.argmin takes it
                if np.sqrt(r2[m]) == dm:
                    best_dist, best_depth, best_parent, best_row = dm, d + 1, e, m
                    break
        if kept > 0:
            head_n[e], head_at[e], rest[e] = k, 0, kept - k
            heapq.heappush(heap, (head_f[e, 0], e))
        # pop the open successor of lowest f: the first minimum of the first row on the heap
        expand = False
        while len(heap) > 0:
            e = heapq.heappop(heap)[1]
            t = head_at[e]
            m, fm = head_j[e, t], head_f[e, t]
            head_at[e] = t + 1
            x, y, z = pos[e, 0] + ex[m], pos[e, 1] + ey[m], pos[e, 2] + ez[m]
            if t + 1 == head_n[e] and rest[e] > 0:  # the head is used up: the next _HEAD
                _successor_f(
                    fa, r2, hg, okm, first, pos[e, 0], pos[e, 1], pos[e, 2], g[e], depth[e], ex,
                    ey, ez, cost, low, high, goal, fac, fac_eps, ae, paths, row_a, row_t, boxes,
                    sc, d_max,
                )  # fmt: skip
                k = _head(fa, r2, head_f[e], head_j[e], fm, m)[0]
                head_n[e], head_at[e], rest[e] = k, 0, rest[e] - k
            if head_at[e] < head_n[e]:  # the expansion's next successor takes its place
                heapq.heappush(heap, (head_f[e, head_at[e]], e))
            dx, dy, dz = x - goal[0], y - goal[1], max(0.0, abs(z - goal[2]) - span)
            dm = np.sqrt(dx * dx + dy * dy + dz * dz)
            gm, dd = g[e] + cost[m], depth[e] + 1
            if dm <= eps:
                found_parent, found_row, found_g, found_dist = e, m, gm, dm
                break
            if dd >= d_max:
                continue
            key = (np.int64(np.rint(x * per_cell)), np.int64(np.rint(y * per_cell)),
                   np.int64(np.rint(z * per_cell)))  # fmt: skip
            c = cells[key] if key in cells else -1
            if c >= 0 and (closed[c, dd] <= gm or closed_f[c, dd] <= fm):
                continue
            if expansions >= max_expansions:
                budget_spent = True
                break
            i, px, py, pz, gi, fi, d, m_in = e, x, y, z, gm, fm, dd, m
            expand = True
            break
    return (
        (found_parent, found_row), parent[:expansions], row[:expansions], found_g, found_dist,
        (best_dist, best_depth, best_parent, best_row),
        expansions, generated, budget_spent,
    )  # fmt: skip
