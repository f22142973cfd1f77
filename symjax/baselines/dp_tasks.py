"""Task 1 / Task 2 with the Diffusion Policy: up to 4 closed-loop executions per test, batched.

The paper runs the policy at most 4 times per test, each execution conditioned on the object's
current position, with an execution count proportional to the start-goal distance. Here:
n = clip(ceil(d_xy / execution_step), 1, max_executions), d_xy the planar start-goal distance and
execution_step = 0.2 m (one exploration primitive moves an object 20 cm, so each leg stays inside
the training distribution). Execution k of n is conditioned on the depth image rendered at the
object's measured position, that position p_0, and the intermediate goal 1/(n - k) of the way
along the straight line from it to the goal in xy (the object's current height for intermediate
goals; the final execution gets the goal itself). Every sampled trajectory is clipped to the
actuators' control range and run in full (t = T) followed by the same epilogue the planner's
partial executions get; between executions the arm is put back home, as in symjax.act.execute.
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from symjax.act.execute import _partial_fn
from symjax.config import Config
from symjax.sim.depth import depth_images
from symjax.sim.scene import HOME_CTRL, Scene


@dataclasses.dataclass
class DPEpisode:
    """One test: the goal, the executions it was given, the goals it was conditioned on and the
    measured object positions (first = start)."""

    goal: np.ndarray
    n_executions: int
    subgoals: list = dataclasses.field(default_factory=list)
    positions: list = dataclasses.field(default_factory=list)

    @property
    def final(self) -> np.ndarray:
        return self.positions[-1]


def n_executions(start: np.ndarray, goal: np.ndarray, step: float, max_n: int) -> np.ndarray:
    """Executions per test [B] from start [B, 3] and goal [B, 3]: ceil(d_xy / step) in 1..max_n."""
    d = np.linalg.norm(np.asarray(goal)[:, :2] - np.asarray(start)[:, :2], axis=1)
    return np.clip(np.ceil(d / step - 1e-9), 1, max_n).astype(int)


def subgoals(p_now: np.ndarray, goal: np.ndarray, left: np.ndarray) -> np.ndarray:
    """Goal [B, 3] of the next execution with `left` [B] executions to go (>= 1)."""
    left = np.asarray(left)[:, None]
    g = np.asarray(p_now, np.float64).copy()
    g[:, :2] += (goal[:, :2] - g[:, :2]) / left
    return np.where(left == 1, goal, g)


def dp_execute(
    cfg: Config, scene: Scene, engine, policy, start_qpos: np.ndarray, goals: np.ndarray, key
) -> list[DPEpisode]:
    """Run the policy on one test per row of start_qpos [B, nq] / goals [B, 3], all tests stepping
    together through the physics engine. Returns one DPEpisode per test."""
    q, tq = scene.obj_qpos, scene.target_qpos
    qpos = np.array(start_qpos, np.float64)
    goals = np.asarray(goals, np.float64)
    counts = n_executions(qpos[:, q : q + 3], goals, cfg.dp.execution_step, cfg.dp.max_executions)
    episodes = [
        DPEpisode(goals[b], int(counts[b]), positions=[qpos[b, q : q + 3].copy()])
        for b in range(len(qpos))
    ]
    partial = _partial_fn(cfg.sim.epilogue_points)
    home = scene.home_qpos()
    ctrl_range = scene.m.actuator_ctrlrange[:7]
    s = cfg.sim
    for k in range(int(counts.max())):
        active = np.nonzero(counts > k)[0]
        start = np.tile(home, (len(qpos), 1))
        start[:, q : q + 7] = qpos[:, q : q + 7]
        if tq is not None:
            start[:, tq : tq + 7] = qpos[:, tq : tq + 7]
        p_now = qpos[:, q : q + 3]
        goal_k = subgoals(p_now, goals, np.maximum(counts - k, 1))
        depth = depth_images(scene, start, s.camera_height, s.depth_size, s.camera_fovy)
        # every test is sampled and simulated (finished ones hold still) so shapes never change
        traj = policy.sample(depth, p_now, goal_k, jax.random.fold_in(key, k), ctrl_range)
        T = traj.shape[1]
        ctrl = np.asarray(partial(traj, np.full(len(qpos), T, np.int32)))
        full = np.broadcast_to(HOME_CTRL, ctrl.shape).copy()
        full[active] = ctrl[active]
        roll = engine.run(start, full)
        for i in active:
            qpos[i] = roll.qpos[i]
            episodes[i].subgoals.append(goal_k[i])
            episodes[i].positions.append(np.asarray(roll.qpos[i, q : q + 3], np.float64))
    return episodes


def run_dp_task(
    cfg: Config, task: int, obj: str, policy, n: int, seed: int, backend: str = "auto"
) -> dict:
    """n seeded tests of `task` on `obj` (the same tests as symjax.act.run_tasks.run_task for this
    seed) with the Diffusion Policy. Task 1 -> errors_cm [n]; Task 2 -> success [n] bool; also the
    episodes, the tests and the executions per test."""
    from symjax.act.run_tasks import run_episodes

    key = jax.random.fold_in(jax.random.key(cfg.dp.seed), 1000 * task + seed)

    def run_batch(scene, engine, qpos, tests, rows, j):
        goals = tests.goal[rows]
        return dp_execute(cfg, scene, engine, policy, qpos, goals, jax.random.fold_in(key, j))

    out = run_episodes(cfg, task, obj, n, seed, backend, run_batch)
    out["executions"] = np.array([ep.n_executions for ep in out["episodes"]])
    return out
