"""Seeded test generators: Task 1 (reposition beyond one primitive's reach) and Task 2 (stack)."""

from __future__ import annotations

import dataclasses

import numpy as np

from symjax.config import Config

TARGET_HEIGHTS = (0.04, 0.06, 0.08, 0.10)  # stacking-block heights (m): a few, so MJX compiles few
TARGET_HALF = 0.04  # the target block is 8 x 8 cm


@dataclasses.dataclass(frozen=True)
class Tests:
    """A batch of planning tests for one object. start [B, 2] xy; goal [B, 3]; for Task 2 the target
    block's xy [B, 2] and height [B] (NaN for Task 1)."""

    task: int
    start: np.ndarray
    goal: np.ndarray
    target_xy: np.ndarray
    target_height: np.ndarray


def task1_tests(cfg: Config, n: int, seed: int, rest_z: float) -> Tests:
    """Start uniform on the exploration area; goal 25-45 cm away (beyond one 20 cm primitive) inside
    the planning bounds, at the object's resting height."""
    rng = np.random.default_rng([1, seed])
    sx, sy = cfg.sim.workspace_x, cfg.sim.workspace_y
    bx, by = cfg.plan.bounds_x, cfg.plan.bounds_y
    start, goal = np.zeros((n, 2)), np.zeros((n, 3))
    for i in range(n):
        while True:
            s = rng.uniform([sx[0], sy[0]], [sx[1], sy[1]])
            ang, dist = rng.uniform(0, 2 * np.pi), rng.uniform(0.25, 0.45)
            g = s + dist * np.array([np.cos(ang), np.sin(ang)])
            if bx[0] + 0.05 < g[0] < bx[1] - 0.05 and by[0] + 0.05 < g[1] < by[1] - 0.05:
                break
        start[i], goal[i] = s, (g[0], g[1], rest_z)
    nan = np.full(n, np.nan)
    return Tests(1, start, goal, np.stack([nan, nan], 1), nan)


def task2_tests(cfg: Config, n: int, seed: int, rest_z: float) -> Tests:
    """Start uniform on the exploration area; a target block of a random height from TARGET_HEIGHTS
    10-25 cm away; goal = resting on its top centre."""
    rng = np.random.default_rng([2, seed])
    sx, sy = cfg.sim.workspace_x, cfg.sim.workspace_y
    start, txy = np.zeros((n, 2)), np.zeros((n, 2))
    height = rng.choice(TARGET_HEIGHTS, size=n)
    for i in range(n):
        while True:
            s = rng.uniform([sx[0], sy[0]], [sx[1], sy[1]])
            ang, dist = rng.uniform(0, 2 * np.pi), rng.uniform(0.10, 0.25)
            t = s + dist * np.array([np.cos(ang), np.sin(ang)])
            if cfg.plan.bounds_x[0] + 0.1 < t[0] < cfg.plan.bounds_x[1] - 0.1 and abs(t[1]) < 0.4:
                break
        start[i], txy[i] = s, t
    goal = np.concatenate([txy, (height + rest_z)[:, None]], axis=1)
    return Tests(2, start, goal, txy, height)


def stacked(final_pos: np.ndarray, tests: Tests, rest_z: float, tol: float = 0.015) -> np.ndarray:
    """Task 2 success [B]: the object rests on top of the target (within its footprint, at its
    top)."""
    on_xy = np.all(np.abs(final_pos[:, :2] - tests.target_xy) < TARGET_HALF, axis=1)
    on_z = np.abs(final_pos[:, 2] - (tests.target_height + rest_z)) < tol
    return on_xy & on_z
