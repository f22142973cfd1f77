"""Planning domain over an effect library: parameters, results, checked inputs, transitions."""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math
from typing import Any

import numpy as np
from scipy.spatial import ConvexHull, QhullError


@dataclasses.dataclass(frozen=True)
class PlanParams:
    """A* settings: `symjax.config.PlanConfig`'s (`from_config`; no defaults of their own) and
    the planner-only ones below. Bounds: the box the object may be planned into (m, world
    frame); `gauge_facets`: how many facets of the library's gauge the heuristic uses per search
    (`search_facets`; 0: the distance bound alone)."""

    d_max: int
    epsilon: float
    action_cost: float
    max_expansions: int
    grid: float
    min_t: int
    bounds_x: tuple[float, float]
    bounds_y: tuple[float, float]
    bounds_z: tuple[float, float] = (-0.05, 0.6)  # below the table to above any lift (m)
    gauge_facets: int = 8
    # the goal is the vertical segment goal ± (0, 0, goal_span) (m) grown by epsilon; 0: a ball
    goal_span: float = 0.0
    # boxes (x0, y0, z0, x1, y1, z1) that the object's predicted path may not enter: a
    # transition (z_a, t) is refused when any of library[z_a, :t] from its node lies inside one
    obstacles: tuple[tuple[float, float, float, float, float, float], ...] = ()
    # per action symbol, a cost (m) added to each of its steps on top of action_cost; (): none
    action_penalty: tuple[float, ...] = ()

    def __post_init__(self):
        box_ok = all(len(b) == 6 and all(b[k] < b[k + 3] for k in range(3)) for b in self.obstacles)
        checks = {
            "d_max >= 0": self.d_max >= 0,
            "epsilon >= 0": self.epsilon >= 0,
            "action_cost >= 0 (the heuristic is admissible only then)": self.action_cost >= 0,
            "max_expansions >= 0": self.max_expansions >= 0,
            "grid > 0": self.grid > 0,
            "min_t >= 1": self.min_t >= 1,
            "gauge_facets >= 0": self.gauge_facets >= 0,
            "goal_span >= 0": self.goal_span >= 0,
            "an obstacle is (x0, y0, z0, x1, y1, z1) with x0 < x1, y0 < y1, z0 < z1": box_ok,
            "action_penalty >= 0 and finite (the heuristic is admissible only then)": all(
                math.isfinite(x) and x >= 0 for x in self.action_penalty
            ),
        }
        for name in ("bounds_x", "bounds_y", "bounds_z"):
            checks[f"{name} low < high"] = getattr(self, name)[0] < getattr(self, name)[1]
        bad = [rule for rule, ok in checks.items() if not ok]
        if bad:
            raise ValueError(f"PlanParams breaks: {', '.join(bad)} (got {self})")

    @classmethod
    def from_config(cls, cfg: Any, **planner: Any) -> PlanParams:
        """The settings of `cfg` (a `PlanConfig`) with the planner-only ones in `planner`
        (bounds_z, gauge_facets, goal_span, obstacles)."""
        shared = [f.name for f in dataclasses.fields(cls) if f.default is dataclasses.MISSING]
        kw = {name: getattr(cfg, name) for name in shared}
        for name in ("bounds_x", "bounds_y"):
            kw[name] = tuple(float(v) for v in kw[name])
        return cls(**kw, **planner)

    @property
    def low(self) -> np.ndarray:
        """Lower corner of the bounds, [3]."""
        return np.array([self.bounds_x[0], self.bounds_y[0], self.bounds_z[0]])

    @property
    def high(self) -> np.ndarray:
        """Upper corner of the bounds, [3]."""
        return np.array([self.bounds_x[1], self.bounds_y[1], self.bounds_z[1]])

    @property
    def boxes(self) -> np.ndarray:
        """The obstacles as float64 [n, 6] (n = 0 without any)."""
        return np.asarray(self.obstacles, np.float64).reshape(-1, 6)


@dataclasses.dataclass(frozen=True, eq=False)
class PlanResult:
    """A plan `[(z_a, t), ...]` (t is the 1-based control point to execute z_a up to) and what the
    library predicts for it: positions [len(steps)+1, 3], the first being the start."""

    steps: list[tuple[int, int]]
    positions: np.ndarray
    reached: bool
    distance: float  # from positions[-1] to the goal (its segment when goal_span > 0), m
    cost: float  # sum over steps of ||Δp|| + action_cost (+ the step's action_penalty)
    expansions: int
    message: str


@dataclasses.dataclass(frozen=True)
class Transitions:
    """The allowed (z_a, t) choices of a library, flattened: effects [M, 3] (m), cost [M],
    action [M] (z_a), t [M] (1-based control point); paths [A, T, 3], the library itself (the
    way each action moves the object, for the obstacle test)."""

    effects: np.ndarray
    cost: np.ndarray
    action: np.ndarray
    t: np.ndarray
    paths: np.ndarray

    @functools.cached_property
    def facets(self) -> np.ndarray:
        """The facets [F, 3] of the moves' gauge (`gauge_facets`), made on first use."""
        a = gauge_facets(self.effects, self.cost)
        a.flags.writeable = False
        return a

    @functools.cached_property
    def max_step(self) -> float:
        """Longest single move (m): bounds how far the object can get in k steps."""
        return float(np.linalg.norm(self.effects, axis=1).max())


def goal_distance(diff: np.ndarray, span: float) -> np.ndarray:
    """Distance of points to the goal segment from their offsets to its centre diff [3, ...]:
    the Euclidean norm with |dz| shortened by `span`, summed in the order the compiled kernel
    uses."""
    dz = np.maximum(0.0, np.abs(diff[2]) - span)
    return np.sqrt(diff[0] * diff[0] + diff[1] * diff[1] + dz * dz)


def check_library(library: Any) -> np.ndarray:
    """The library as float64 [A, T, 3], or ValueError."""
    lib = np.asarray(library, dtype=np.float64)
    if lib.ndim != 3 or lib.shape[2] != 3 or lib.shape[0] == 0 or lib.shape[1] == 0:
        raise ValueError(f"library must have shape [A, T, 3] with A, T >= 1, got {lib.shape}")
    if not np.isfinite(lib).all():
        raise ValueError(f"library holds {int((~np.isfinite(lib)).sum())} non-finite values")
    return lib


def check_point(x: Any, name: str) -> np.ndarray:
    """A finite position [3] as float64, or ValueError."""
    p = np.asarray(x, dtype=np.float64)
    if p.shape != (3,):
        raise ValueError(f"{name} must be a 3D position of shape [3], got shape {p.shape}")
    if not np.isfinite(p).all():
        raise ValueError(f"{name} must be finite, got {p}")
    return p


def in_bounds(points: np.ndarray, params: PlanParams) -> np.ndarray:
    """Which points [N, 3] lie inside the bounds (edges included): [N] bool."""
    return np.all((points >= params.low) & (points <= params.high), axis=-1)


def transitions(library: Any, allowed: Any, params: PlanParams) -> Transitions:
    """Flatten the allowed actions of library [A, T, 3] and their partial executions t >= min_t,
    one row per half-grid cell of effect (the cheapest). The result
    is cached (a run plans many times with the same few (object symbol, support) pairs): keyed
    by where the library's memory lies, its mask and the parameters, and used only when the
    library still holds the values it was made from."""
    arr = np.asarray(library)
    where = arr.__array_interface__["data"][0] if arr.dtype.kind == "f" else None
    mask = np.asarray(allowed)
    key = (where, arr.shape, arr.strides, arr.dtype.str, mask.tobytes(), mask.dtype.str)
    key += (params.min_t, params.grid, params.action_cost, params.action_penalty)
    hit = _TRANSITIONS.get(key) if where is not None else None
    if hit is not None and np.array_equal(hit[0], arr):
        return hit[1]
    lib = check_library(arr)
    A, T, _ = lib.shape
    if mask.shape != (A,):
        raise ValueError(f"allowed must be a [A] = [{A}] mask, got shape {mask.shape}")
    if mask.dtype != bool:
        if not np.isin(mask, (0, 1)).all():
            raise ValueError("allowed must be a boolean mask over action symbols, not indices")
        mask = mask.astype(bool)
    if not mask.any():
        raise ValueError("no allowed action: the support mask excludes every action symbol")
    if params.min_t > T:
        raise ValueError(f"min_t = {params.min_t} exceeds the library's T = {T} control points")
    actions = np.flatnonzero(mask)
    ts = np.arange(params.min_t, T + 1)
    effects = lib[actions][:, params.min_t - 1 :, :].reshape(-1, 3)
    cost = np.linalg.norm(effects, axis=1) + params.action_cost
    if params.action_penalty:
        if len(params.action_penalty) != A:
            raise ValueError(
                f"action_penalty must hold one cost per action symbol ({A}), got "
                f"{len(params.action_penalty)}"
            )
        cost = cost + np.repeat(np.asarray(params.action_penalty)[actions], len(ts))
    # one row per cell round(e / (grid / 2)), the cheapest (ties: the first): two merged moves
    # end within half a closed-set cell of each other per axis, so the search loses nothing it
    # could tell apart (partial executions a few mm apart, actions with the same effect)
    keep = np.sort(
        cheapest_per_cell(np.round(effects / (params.grid / 2)).astype(np.int64).T, cost)
    )
    a, t = np.repeat(actions, len(ts)), np.tile(ts, len(actions))
    arrays = [np.ascontiguousarray(x[keep]) for x in (effects, cost, a, t)]
    arrays.append(np.array(lib, np.float64))  # a copy: the caller keeps its array writeable
    for x in arrays:
        x.flags.writeable = False  # cached and shared
    tr = Transitions(*arrays)
    if where is not None:
        if len(_TRANSITIONS) >= _CACHED:
            del _TRANSITIONS[next(iter(_TRANSITIONS))]  # the oldest
        _TRANSITIONS[key] = (arr.copy(), tr)
    return tr


_CACHED = 64  # transitions kept: every (object symbol, support mask) a run plans with
_TRANSITIONS: dict = {}  # key -> (the library's values, its Transitions)


def blocked(tr: Transitions, points: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Which transitions [n, M] would carry an object at points [n, 3] into one of boxes [b, 6]:
    row m's path is paths[action[m], :t[m]], blocked from the first point that lies in a box
    the path (the node itself before it) has been outside of. An object that starts in a box
    (beside the target, inside its clearance) may move within it and out; never back in."""
    A, T, _ = tr.paths.shape
    pts = points[:, None, None, :] + tr.paths[None]  # [n, A, T, 3]
    hit = np.zeros(pts.shape[:3], bool)
    for box in boxes:
        inb = np.all((pts >= box[:3]) & (pts <= box[3:]), axis=-1)  # [n, A, T]
        out0 = ~np.all((points >= box[:3]) & (points <= box[3:]), axis=-1)  # [n]
        left = np.logical_or.accumulate(~inb, axis=2)  # outside at or before point k
        been_out = out0[:, None, None] | np.concatenate(
            [np.zeros(inb.shape[:2] + (1,), bool), left[:, :, :-1]], axis=2
        )
        hit |= inb & been_out
    first = np.where(hit.any(axis=2), hit.argmax(axis=2), T)  # [n, A]
    return tr.t[None, :] > first[:, tr.action]


def gauge_facets(effects: np.ndarray, cost: np.ndarray) -> np.ndarray:
    """Facets a [F, 3] with a · e_m <= cost_m for every move e_m [M, 3] of cost_m [M] > 0.

    They bound the cost of any path: moves summing to δ cost at least a · δ for every facet,
    since Σ cost_m >= Σ a · e_m = a · δ. The tightest such bound is the gauge of the convex hull
    of 0 and the points e_m / cost_m (the cheapest way to make δ from moves used any real number
    of times), and its facets not through the origin, scaled to a · x <= 1, are these a. Qhull
    computes them; the effects of a library whose moves span less than three dimensions (or too
    few of them for a hull) give facets from 26 fixed directions instead (a looser polytope
    around the same points). Each a is then scaled down by its round-off (and 1e-9), so that the
    bound holds for every row as computed."""
    ok = cost > 0  # a zero move of zero cost bounds nothing
    pts = effects[ok] / cost[ok, None]
    a = np.zeros((0, 3))
    if len(pts) >= 3:
        try:
            eq = ConvexHull(np.vstack([np.zeros(3), pts])).equations  # n · x + c <= 0 inside
            off = -eq[:, 3]
            a = eq[off > 1e-12, :3] / off[off > 1e-12, None]
        except QhullError:
            pass
    if len(a) == 0 and len(pts):
        d = np.array([v for v in itertools.product((-1.0, 0.0, 1.0), repeat=3) if any(v)])
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        reach = (d @ pts.T).max(axis=1)  # how far along d the points go
        a = d[reach > 1e-12] / reach[reach > 1e-12, None]
    if len(a):
        over = (a @ pts.T).max(axis=1)  # 1 up to qhull's round-off; 1e-9 more leaves a margin
        a = a / (np.maximum(1.0, over) * (1.0 + 1e-9))[:, None]
        a = a[(a @ effects[ok].T <= cost[ok]).all(axis=1)]  # none, unless round-off is extreme
    return np.ascontiguousarray(a, dtype=np.float64)


def search_facets(
    tr: Transitions, p0: np.ndarray, goal: np.ndarray, params: PlanParams
) -> tuple[np.ndarray, np.ndarray]:
    """The params.gauge_facets facets of tr (a [K, 3]) that bound the start's cost to the goal
    region most, and epsilon |a| + goal_span |a_z| [K]: the search's heuristic is the larger of
    the distance bound and max_k a_k · (goal - p) - epsilon |a_k| - goal_span |a_k,z| (the
    cheapest point of the goal region, for each facet), or max(0, ...). A fixed set of facets
    per search keeps that a function of p alone, and it is consistent: one move e_m changes it by
    at most max_k a_k · e_m <= cost_m."""
    a = tr.facets
    if len(a) == 0 or params.gauge_facets == 0:
        return np.zeros((0, 3)), np.zeros(0)
    # the goal region's cheapest point along a: the ball's epsilon and the segment's span
    norms = np.sqrt((a * a).sum(axis=1))
    a_eps = params.epsilon * norms + params.goal_span * np.abs(a[:, 2])
    if len(a) <= params.gauge_facets:
        return a, a_eps
    d = goal - p0
    score = a[:, 0] * d[0] + a[:, 1] * d[1] + a[:, 2] * d[2] - a_eps
    top = np.argpartition(-score, params.gauge_facets)[: params.gauge_facets]
    return np.ascontiguousarray(a[top]), a_eps[top]


def cheapest_per_cell(cells: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Indices keeping the lowest-g point of each cell (ties: the first): cells [k, n] (k
    integer keys per point), g [n]."""
    order = np.lexsort((g, *cells[::-1]))
    first = np.ones(len(order), bool)
    first[1:] = np.any(cells[:, order[1:]] != cells[:, order[:-1]], axis=0)
    return order[first]


def check_start_goal(start: Any, goal: Any, params: PlanParams) -> tuple[np.ndarray, np.ndarray]:
    """Start and goal as [3] float64; the start must lie inside the bounds."""
    p0, goal = check_point(start, "start"), check_point(goal, "goal")
    if not in_bounds(p0, params):
        raise ValueError(
            f"start {np.round(p0, 4).tolist()} lies outside the planning bounds "
            f"x {params.bounds_x}, y {params.bounds_y}, z {params.bounds_z}"
        )
    return p0, goal


def execute_prediction(library: Any, start: Any, steps: list[tuple[int, int]]) -> np.ndarray:
    """Positions [k+1, 3] that library [A, T, 3] predicts for `steps` [(z_a, t)] from start [3]."""
    lib = check_library(library)
    A, T, _ = lib.shape
    positions = [check_point(start, "start")]
    for a, t in steps:
        if not (0 <= a < A and 1 <= t <= T):
            raise ValueError(f"step {(a, t)} outside the library's A = {A}, T = {T}")
        positions.append(positions[-1] + lib[a, t - 1])
    return np.stack(positions)


def not_reached(distance: float, reason: str) -> str:
    """The message of a plan that ends `distance` (m) from the goal."""
    return f"goal not reached: closest plan ends {_length(distance)} away ({reason})"


def reached(steps: int, distance: float, expansions: int) -> str:
    """The message of a plan that reaches the goal."""
    n = f"{steps} step" + ("" if steps == 1 else "s")
    return f"reached in {n}, {_length(distance)} from the goal ({expansions} expansions)"


def _length(x: float) -> str:
    """A distance in m as cm, or mm below 1 cm."""
    return f"{100 * x:.1f} cm" if x >= 0.01 else f"{1000 * x:.1f} mm"
