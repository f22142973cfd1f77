"""Seeded test generators: Task 1 (reposition beyond one primitive's reach) and Task 2 (stack).

Tests happen where the agent explored: starts, goals and target blocks all lie on the
exploration workspace (`SimConfig.workspace_x/_y`), as in the paper, whose advantage over the
Diffusion Policy is in-distribution generalisation.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from symjax.config import Config
from symjax.planning import PlanParams

TARGET_HEIGHTS = (0.04, 0.06, 0.08, 0.10)  # stacking-block heights (m): a few, so MJX compiles few
TARGET_HALF = 0.04  # the target block is 8 x 8 cm
CLEARANCE = 0.01  # planned paths keep this far from the target block (m)
# Task 2's goal: the object held this far above resting on the target's top (m), then let go
DROP_RANGE = (0.01, 0.10)
GOAL_MARGIN = 0.03  # Task 1 goals lie this far inside the workspace (m)
MAX_DRAWS = 10_000  # per test, before the bounds are declared to leave no valid test


class TaskError(ValueError):
    """The config leaves no valid test (the message says which bounds)."""


@dataclasses.dataclass(frozen=True)
class Tests:
    """A batch of planning tests for one object. start [B, 2] xy; goal [B, 3]; for Task 2 the target
    block's xy [B, 2] and height [B] (NaN for Task 1)."""

    task: int
    start: np.ndarray
    goal: np.ndarray
    target_xy: np.ndarray
    target_height: np.ndarray

    def take(self, rows) -> Tests:
        """The tests of `rows`, in that order."""
        rows = np.asarray(rows, int)
        return Tests(self.task, self.start[rows], self.goal[rows], self.target_xy[rows],
                     self.target_height[rows])  # fmt: skip


def _inside(p: np.ndarray, cfg: Config, margin: float) -> bool:
    (x0, x1), (y0, y1) = cfg.sim.workspace_x, cfg.sim.workspace_y
    return x0 + margin <= p[0] <= x1 - margin and y0 + margin <= p[1] <= y1 - margin


def _draw(rng, cfg: Config, d_range: tuple[float, float], margin: float, what: str, apart=None):
    """(start [2], point [2]): a start uniform on the workspace and a point d_range away in a
    uniform direction, `margin` inside the workspace and, with apart [2], not within apart of the
    start on both axes; TaskError after MAX_DRAWS tries."""
    (x0, x1), (y0, y1) = cfg.sim.workspace_x, cfg.sim.workspace_y
    for _ in range(MAX_DRAWS):
        s = rng.uniform([x0, y0], [x1, y1])
        ang, dist = rng.uniform(0, 2 * np.pi), rng.uniform(*d_range)
        p = s + dist * np.array([np.cos(ang), np.sin(ang)])
        if _inside(p, cfg, margin) and (apart is None or not np.all(np.abs(p - s) < apart)):
            return s, p
    raise TaskError(
        f"no {what} {d_range[0]:.2f}-{d_range[1]:.2f} m from a start fits {margin:.2f} m inside "
        f"the workspace x {cfg.sim.workspace_x}, y {cfg.sim.workspace_y} "
        f"({MAX_DRAWS} draws): widen --sim.workspace-x / --sim.workspace-y"
    )


def task1_tests(cfg: Config, n: int, seed: int, rest_z: float) -> Tests:
    """Start uniform on the workspace; goal 25-45 cm away (beyond one 20 cm primitive), on the
    workspace too, at the object's resting height."""
    rng = np.random.default_rng([1, seed])
    start, goal = np.zeros((n, 2)), np.zeros((n, 3))
    for i in range(n):
        s, g = _draw(rng, cfg, (0.25, 0.45), GOAL_MARGIN, "Task 1 goal")
        start[i], goal[i] = s, (g[0], g[1], rest_z)
    nan = np.full(n, np.nan)
    return Tests(1, start, goal, np.stack([nan, nan], 1), nan)


def task2_tests(
    cfg: Config, n: int, seed: int, rest_z: float, half_extent: np.ndarray | None = None
) -> Tests:
    """Start uniform on the workspace; a target block of a random height from TARGET_HEIGHTS
    10-25 cm away, its footprint on the workspace and clear of the object's (half_extent [>= 2]
    of the object at rest, None: a point): the object's centre outside the planner's obstacle,
    the target grown by the object's half size and CLEARANCE (`target_obstacles`); goal = the
    middle of the DROP_RANGE segment above resting on its top centre (`drop_span`: the plan ends
    holding the object anywhere along it, over the target, and the epilogue lets it go)."""
    rng = np.random.default_rng([2, seed])
    start, txy = np.zeros((n, 2)), np.zeros((n, 2))
    height = rng.choice(TARGET_HEIGHTS, size=n)
    apart = None if half_extent is None else obstacle_half(half_extent)
    for i in range(n):
        start[i], txy[i] = _draw(rng, cfg, (0.10, 0.25), TARGET_HALF, "Task 2 target", apart)
    mid = (DROP_RANGE[0] + DROP_RANGE[1]) / 2
    goal = np.concatenate([txy, (height + rest_z + mid)[:, None]], axis=1)
    return Tests(2, start, goal, txy, height)


def make_tests(cfg: Config, task: int, n: int, seed: int, scene) -> Tests:
    """The n seeded tests `seed` of `task` for the object of `scene` (its resting height and, in
    Task 2, its half extents, so that the target is drawn clear of it)."""
    if task == 1:
        return task1_tests(cfg, n, seed, scene.rest_z)
    return task2_tests(cfg, n, seed, scene.rest_z, scene.half_extent)


def drop_span(task: int) -> float:
    """Half-length (m) of the vertical goal segment of a task's tests (`PlanParams.goal_span`)."""
    return (DROP_RANGE[1] - DROP_RANGE[0]) / 2 if task == 2 else 0.0


def obstacle_half(half_extent) -> np.ndarray:
    """Half size [2] (x, y) of the target block grown by an object's half extents and CLEARANCE:
    the box its centre must stay out of."""
    return TARGET_HALF + np.asarray(half_extent[:2], np.float64) + CLEARANCE


def target_obstacles(tests: Tests, half_extent: np.ndarray, rest_z: float) -> list[tuple]:
    """Per test, the boxes its planner must keep the object's centre out of: for Task 2 the target
    block grown by the object's half size and CLEARANCE (so that the object passes beside it or
    above its top), for Task 1 none. -> [B] tuples of (x0, y0, z0, x1, y1, z1) boxes."""
    if tests.task != 2:
        return [()] * len(tests.start)
    grow = obstacle_half(half_extent)
    out = []
    for (x, y), h in zip(tests.target_xy, tests.target_height, strict=True):
        top = float(h + rest_z + CLEARANCE)
        out.append(((x - grow[0], y - grow[1], -1.0, x + grow[0], y + grow[1], top),))
    return out


def task_params(
    cfg: Config, tests: Tests, half_extent: np.ndarray, rest_z: float
) -> list[PlanParams]:
    """The planner's settings for each test [B]: cfg.plan's, with Task 2's goal segment and
    target block as an obstacle."""
    base = PlanParams.from_config(cfg.plan)
    if tests.task != 2:
        return [base] * len(tests.start)
    return [
        PlanParams.from_config(cfg.plan, goal_span=drop_span(2), obstacles=boxes)
        for boxes in target_obstacles(tests, half_extent, rest_z)
    ]


def stacked(final_pos: np.ndarray, tests: Tests, rest_z: float, tol: float = 0.015) -> np.ndarray:
    """Task 2 success [B]: the object rests on top of the target (its centre over the target's
    footprint, at the height of resting on its top)."""
    on_xy = np.all(np.abs(final_pos[:, :2] - tests.target_xy) < TARGET_HALF, axis=1)
    on_z = np.abs(final_pos[:, 2] - (tests.target_height + rest_z)) < tol
    return on_xy & on_z
