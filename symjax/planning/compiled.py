"""The library A* of `astar.search` compiled with numba: one node at a time, table successors."""

from __future__ import annotations

import numba as nb
import numpy as np

_EMPTY = np.iinfo(np.int64).min  # an unused hash-table bucket

# Helpers are inlined: a call that passes arrays costs an atomic refcount pair, which in the
# successor loop took most of the time.
_inline = nb.njit(cache=True, inline="always")


@nb.njit(cache=True)
def _grown(a: np.ndarray, n: int) -> np.ndarray:
    """A copy of a with n rows, its rows first."""
    out = np.empty((n,) + a.shape[1:], a.dtype)
    out[: a.shape[0]] = a
    return out


@nb.njit(cache=True)
def _rehashed(keys: np.ndarray, vals: np.ndarray, at_least: int):
    """The table's entries in a table of at least `at_least` buckets (a power of two)."""
    buckets = keys.shape[0]
    while buckets < at_least:
        buckets *= 2
    new_keys = np.empty((buckets, 4), np.int64)
    new_vals = np.full(buckets, _EMPTY, np.int64)
    for b in range(keys.shape[0]):
        if vals[b] != _EMPTY:
            k0, k1, k2, k3 = keys[b, 0], keys[b, 1], keys[b, 2], keys[b, 3]
            nb_ = _find(new_keys, new_vals, k0, k1, k2, k3)
            new_keys[nb_, 0], new_keys[nb_, 1], new_keys[nb_, 2] = k0, k1, k2
            new_keys[nb_, 3], new_vals[nb_] = k3, vals[b]
    return new_keys, new_vals


@_inline
def _lower(pm: np.ndarray, slot: int, depth: int, g: float) -> None:
    """Record g at `depth` in a prefix-min row: pm[slot, d] = min g of any entry at depth <= d."""
    for d in range(depth, pm.shape[1]):
        if g < pm[slot, d]:
            pm[slot, d] = g


@_inline
def _find(keys: np.ndarray, vals: np.ndarray, k0: int, k1: int, k2: int, k3: int) -> int:
    """Bucket holding key (k0, k1, k2, k3) (grid cell, flag) in the open-addressing table
    (keys [B, 4], vals [B], B a power of two), or the empty bucket where it would go."""
    mask = keys.shape[0] - 1
    h = np.uint64(0x9E3779B97F4A7C15)
    for k in (k0, k1, k2, k3):  # splitmix64 over the four words
        h = (h ^ np.uint64(k)) * np.uint64(0xBF58476D1CE4E5B9)
        h ^= h >> np.uint64(31)
    b = np.int64(h & np.uint64(mask))
    while vals[b] != _EMPTY:
        if keys[b, 0] == k0 and keys[b, 1] == k1 and keys[b, 2] == k2 and keys[b, 3] == k3:
            return b
        b = (b + 1) & mask
    return b


@_inline
def _before(hf: np.ndarray, hn: np.ndarray, a: int, b: int) -> bool:
    """Heap order: lower f first, then the older node (lower id)."""
    return hf[a] < hf[b] or (hf[a] == hf[b] and hn[a] < hn[b])


@_inline
def _push(hf: np.ndarray, hn: np.ndarray, size: int, f: float, node: int) -> None:
    """Binary min-heap of (f [n], node [n]) arrays holding `size` entries (room for one more):
    add (f, node)."""
    hf[size], hn[size] = f, node
    i = size
    while i > 0:
        up = (i - 1) >> 1
        if not _before(hf, hn, i, up):
            break
        hf[i], hf[up] = hf[up], hf[i]
        hn[i], hn[up] = hn[up], hn[i]
        i = up


@_inline
def _pop(hf: np.ndarray, hn: np.ndarray, size: int) -> int:
    """The node of the first of `size` entries; the last entry refills the top (size - 1 left)."""
    node = hn[0]
    size -= 1
    hf[0], hn[0] = hf[size], hn[size]
    i = 0
    while True:
        c = 2 * i + 1
        if c >= size:
            break
        if c + 1 < size and _before(hf, hn, c + 1, c):
            c += 1
        if not _before(hf, hn, c, i):
            break
        hf[i], hf[c] = hf[c], hf[i]
        hn[i], hn[c] = hn[c], hn[i]
        i = c
    return node


@nb.njit(cache=True)
def astar_table(
    eff: np.ndarray,
    cost: np.ndarray,
    p0: np.ndarray,
    goal: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    eps: float,
    action_cost: float,
    d_max: int,
    max_step: float,
    grid: float,
    max_expansions: int,
    slack: float,
    tie: float,
    cap: int,
):
    """A* from p0 [3] to goal [3] over successors p + eff[m] (cost[m]), as `astar.search`
    documents it (heuristic, pruning to the steps left, closed set of (cell, depth, g)), except
    that nodes are expanded one at a time and a generated node is dropped at once when a node of
    its cell (and side of the goal ball) was generated at no larger depth with no larger g.

    One hash table maps (cell, in the goal ball) to a slot; per slot two prefix-min rows over
    depth hold the lowest g generated (`seen`) and expanded (`closed`) at depth <= d. Expanded
    nodes lie outside the goal ball, so a node's closed row is that of its own slot. A slot is
    made only for a node that is then stored, so slots never outnumber stored nodes. The arrays
    start with room for `cap` nodes and double, between expansions, when an expansion might
    not fit (reassigning them in the successor loop would cost refcounting there).

    Returns (goal node or -1; parent [n], row [n], g [n], dist [n] of the stored nodes;
    (closest distance, its depth, parent node, row); expansions; generated; budget spent)."""
    M = eff.shape[0]
    ex, ey, ez = eff[:, 0].copy(), eff[:, 1].copy(), eff[:, 2].copy()
    r2 = np.empty(M)
    pos = np.empty((cap, 3))
    g = np.empty(cap)
    dist = np.empty(cap)
    depth = np.empty(cap, np.int64)
    parent = np.empty(cap, np.int64)
    row = np.empty(cap, np.int64)
    slot = np.empty(cap, np.int64)
    hf, hn = np.empty(cap), np.empty(cap, np.int64)  # open list: f and node (node id = age)
    buckets = 1
    while buckets < 2 * cap:  # load factor <= 1/2
        buckets *= 2
    keys = np.empty((buckets, 4), np.int64)
    vals = np.full(buckets, _EMPTY, np.int64)
    seen = np.empty((cap, d_max + 1))  # rows set when their slot is made
    closed = np.empty((cap, d_max + 1))

    d0 = np.sqrt(np.sum((p0 - goal) ** 2))
    c0, c1 = np.int64(np.rint(p0[0] / grid)), np.int64(np.rint(p0[1] / grid))
    c2 = np.int64(np.rint(p0[2] / grid))
    b = _find(keys, vals, c0, c1, c2, np.int64(0))
    keys[b, 0], keys[b, 1], keys[b, 2], keys[b, 3], vals[b] = c0, c1, c2, 0, 0
    n_slots = 1
    for k in range(d_max + 1):
        seen[0, k], closed[0, k] = 0.0, np.inf
    for k in range(3):
        pos[0, k] = p0[k]
    g[0], dist[0], depth[0], parent[0], row[0], slot[0] = 0.0, d0, 0, -1, -1, 0
    n = 1
    gap0 = max(0.0, d0 - eps)
    need0 = 0.0 if gap0 <= 0 else max(1.0, np.ceil(gap0 / max_step - slack))
    h0 = gap0 + action_cost * need0
    _push(hf, hn, 0, h0 + tie * h0, 0)
    size = 1
    best_dist, best_depth, best_parent, best_row = d0, 0, -1, -1
    best_r2 = d0 * d0 * (1 + 1e-9)  # squared distances above it cannot be closer
    expansions, generated, budget_spent, found = 0, 0, False, -1

    while size > 0:
        i = _pop(hf, hn, size)
        size -= 1
        if dist[i] <= eps:
            found = i
            break
        d = depth[i]
        if d >= d_max or closed[slot[i], d] <= g[i]:
            continue
        if expansions >= max_expansions:
            budget_spent = True
            break
        _lower(closed, slot[i], d, g[i])
        expansions += 1
        if n + M > cap:  # room for every successor as a node (and a slot): grow, rarely
            cap = 2 * (n + M)
            pos, g, dist = _grown(pos, cap), _grown(g, cap), _grown(dist, cap)
            depth, parent, row = _grown(depth, cap), _grown(parent, cap), _grown(row, cap)
            slot, hf, hn = _grown(slot, cap), _grown(hf, cap), _grown(hn, cap)
            seen, closed = _grown(seen, cap), _grown(closed, cap)
            keys, vals = _rehashed(keys, vals, 2 * cap)
        left = d_max - d - 1
        px, py, pz, gi = pos[i, 0], pos[i, 1], pos[i, 2], g[i]
        # pass 1 (vectorised by LLVM): squared distance to the goal, inf out of the bounds
        for m in range(M):
            x, y, z = px + ex[m], py + ey[m], pz + ez[m]
            inside = (x >= low[0]) & (x <= high[0]) & (y >= low[1]) & (y <= high[1])
            inside &= (z >= low[2]) & (z <= high[2])
            dx, dy, dz = x - goal[0], y - goal[1], z - goal[2]
            r2[m] = dx * dx + dy * dy + dz * dz if inside else np.inf
        # a superset of the kept successors (n(p) <= steps left), each tested exactly below
        reach = eps if left <= 0 or max_step <= 0 else eps + max_step * (left + 2 * slack)
        reach2 = reach * reach * (1 + 1e-9)
        for m in range(M):
            q = r2[m]
            if q == np.inf:
                continue
            generated += 1
            if q <= best_r2:
                dm = np.sqrt(q)
                if dm < best_dist or (dm == best_dist and d + 1 < best_depth):
                    best_dist, best_depth, best_parent, best_row = dm, d + 1, i, m
                    best_r2 = q
            if q > reach2:
                continue
            dm = np.sqrt(q)
            gap = max(0.0, dm - eps)
            if gap > 0:  # keep n(p) <= steps left
                if max_step <= 0 or left <= 0 or gap / max_step - slack > left:
                    continue
            x, y, z = px + ex[m], py + ey[m], pz + ez[m]
            gm = gi + cost[m]
            k0, k1 = np.int64(np.rint(x / grid)), np.int64(np.rint(y / grid))
            k2, k3 = np.int64(np.rint(z / grid)), np.int64(dm <= eps)
            b = _find(keys, vals, k0, k1, k2, k3)
            if vals[b] == _EMPTY:
                keys[b, 0], keys[b, 1], keys[b, 2], keys[b, 3], vals[b] = k0, k1, k2, k3, n_slots
                for k in range(d_max + 1):
                    seen[n_slots, k], closed[n_slots, k] = np.inf, np.inf
                n_slots += 1
            s = vals[b]
            if seen[s, d + 1] <= gm:
                continue
            _lower(seen, s, d + 1, gm)
            need = 0.0 if gap <= 0 else max(1.0, np.ceil(gap / max_step - slack))
            h = gap + action_cost * need
            pos[n, 0], pos[n, 1], pos[n, 2] = x, y, z
            g[n], dist[n], depth[n], parent[n], row[n], slot[n] = gm, dm, d + 1, i, m, s
            _push(hf, hn, size, gm + h + tie * h, n)
            size += 1
            n += 1
    return (
        found, parent[:n], row[:n], g[:n], dist[:n],
        (best_dist, best_depth, best_parent, best_row),
        expansions, generated, budget_spent,
    )  # fmt: skip
