"""Task 1 / Task 2 with the Diffusion Policy: up to 4 receding-horizon executions per test, batched.

The paper runs the policy at most 4 times per test, each execution conditioned on the object's
current position, with an execution count proportional to the start-goal distance. Here:
n = clip(ceil(d_xy / execution_step), 1, max_executions), d_xy the planar start-goal distance and
execution_step = 0.2 m (one exploration primitive moves an object 20 cm, so each leg stays inside
the training distribution). Execution k of n aims at the intermediate goal 1/(n - k) of the way
along the straight line from the object's measured position to the goal in xy (the object's
current height for intermediate goals; the final execution gets the goal itself).

Each execution is closed-loop as in the reference: ceil(T / n_act) chunks; before each, the policy
observes the object's positions and the joint commands at the last n_obs control points (the
arm's home pose and the resting object, repeated, before the first chunk, as training windows
are padded at t = 0), samples H actions and executes rows n_obs-1 .. n_obs-1+n_act-1 of them
(clipped to the actuators' control range); the physics state (qpos, qvel, the solver's warm
start, the last command) carries over from chunk to chunk (symjax.envs.stepping, which the
Gymnasium environments symjax/Task1-v0 and symjax/Task2-v0 step through too). The depth image is
rendered once per execution, at its start, and conditions every chunk of it: training windows
all get their interaction's image from before the arm moved. After the chunks comes the epilogue the
planner's partial executions get (open, lift, settle), from the last command and the carried
state; between executions the arm is put back home at rest, as in symjax.act.execute.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import numpy as np

from symjax.act.run_tasks import run_episodes
from symjax.config import Config
from symjax.envs.stepping import Carry, at_rest, home_start, release, run_chunk
from symjax.sim.backends import Rollout
from symjax.sim.depth import depth_images
from symjax.sim.scene import HOME_CTRL, Scene


@dataclasses.dataclass
class DPEpisode:
    """One test: the goal, the executions it was given, the goals it was conditioned on, the
    measured object positions (first = start) and the policy samples it took."""

    goal: np.ndarray
    n_executions: int
    subgoals: list = dataclasses.field(default_factory=list)
    positions: list = dataclasses.field(default_factory=list)
    samples: int = 0
    # per execution, every command it sent [chunks * n_action_steps + epilogue, 7] (the epilogue
    # last), from the arm at home at rest: for replays
    ctrls: list = dataclasses.field(default_factory=list)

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


def n_chunks(T: int, n_act: int) -> int:
    """Chunks per execution: enough n_act-point chunks to cover a T-point primitive."""
    return math.ceil(T / n_act)


def execution(
    scene: Scene,
    engine,
    policy,
    start_qpos: np.ndarray,
    depth: np.ndarray,
    goal: np.ndarray,
    active: np.ndarray,
    key: jax.Array,
    n_obs: int,
    n_act: int,
    chunks: int,
    ctrl_range=None,
) -> tuple[Carry, Rollout]:
    """One execution of every row: `chunks` rounds of observe, sample, execute n_act control
    points (symjax.envs.stepping.run_chunk), from start_qpos [B, nq] (at rest, arm at home)
    towards goal [B, 3], conditioned on depth [B, 64, 64]; rows not `active` [B] bool hold the
    home pose. The object positions come from the same sensor the dataset records.
    -> (the carry after the last chunk, its Rollout)."""
    q = scene.obj_qpos
    carry = at_rest(start_qpos)
    p0 = np.asarray(start_qpos[:, q : q + 3], np.float32)
    pos_hist = [p0] * n_obs  # [B, 3] per control point, oldest first
    cmd_hist = [carry.prev] * n_obs
    roll = None
    for c in range(chunks):
        pred = policy.sample(
            depth,
            np.stack(pos_hist[-n_obs:], axis=1),
            np.stack(cmd_hist[-n_obs:], axis=1),
            goal,
            jax.random.fold_in(key, c),
            ctrl_range,
        )
        chunk = np.array(pred[:, n_obs - 1 : n_obs - 1 + n_act], np.float32)
        chunk[~active] = HOME_CTRL
        carry, roll = run_chunk(engine, carry, chunk)
        pos = scene.sensor(roll.sensordata, "object_pos").astype(np.float32)  # [B, n_act, 3]
        pos_hist += list(pos.transpose(1, 0, 2))
        cmd_hist += list(chunk.transpose(1, 0, 2))
    return carry, roll


def receding_horizon(*args, **kwargs) -> tuple[Rollout, np.ndarray]:
    """execution(...) -> (final Rollout of the last chunk, executed ctrl [B, chunks * n_act, 7])."""
    carry, roll = execution(*args, **kwargs)
    return roll, np.concatenate(carry.executed, axis=1)


def dp_execute(
    cfg: Config, scene: Scene, engine, policy, start_qpos: np.ndarray, goals: np.ndarray, key
) -> list[DPEpisode]:
    """Run the policy on one test per row of start_qpos [B, nq] / goals [B, 3], all tests stepping
    together through the physics engine. Returns one DPEpisode per test."""
    q = scene.obj_qpos
    c, s = cfg.dp, cfg.sim
    qpos = np.array(start_qpos, np.float64)
    goals = np.asarray(goals, np.float64)
    counts = n_executions(qpos[:, q : q + 3], goals, c.execution_step, c.max_executions)
    episodes = [
        DPEpisode(goals[b], int(counts[b]), positions=[qpos[b, q : q + 3].copy()])
        for b in range(len(qpos))
    ]
    ctrl_range = scene.m.actuator_ctrlrange[:7]
    chunks = n_chunks(s.T, c.n_action_steps)
    for k in range(int(counts.max())):
        active = counts > k
        start = home_start(scene, qpos)
        p_now = qpos[:, q : q + 3]
        goal_k = subgoals(p_now, goals, np.maximum(counts - k, 1))
        depth = (  # a low-dim policy sees no image
            depth_images(scene, start, s.camera_height, s.depth_size, s.camera_fovy)
            if c.obs == "image"
            else None
        )
        # every test is sampled and simulated (finished ones hold still) so shapes never change
        carry, _ = execution(
            scene, engine, policy, start, depth, goal_k, active, jax.random.fold_in(key, k),
            c.n_obs_steps, c.n_action_steps, chunks, ctrl_range,
        )  # fmt: skip
        carry, _ = release(engine, carry, s.epilogue_points, active)
        sent = np.concatenate(carry.executed, axis=1)
        for i in np.nonzero(active)[0]:
            qpos[i] = carry.qpos[i]
            episodes[i].subgoals.append(goal_k[i])
            episodes[i].positions.append(np.asarray(carry.qpos[i, q : q + 3], np.float64))
            episodes[i].samples += chunks
            episodes[i].ctrls.append(sent[i])
    return episodes


def run_dp_task(
    cfg: Config, task: int, obj: str, policy, n: int, seed: int, backend: str = "auto"
) -> dict:
    """n seeded tests of `task` on `obj` (the same tests as symjax.act.run_tasks.run_task for this
    seed) with the Diffusion Policy. Task 1 -> errors_cm [n]; Task 2 -> success [n] bool; also the
    episodes, the tests and the executions per test."""
    key = jax.random.fold_in(jax.random.key(cfg.dp.seed), 1000 * task + seed)

    def run_batch(scene, engine, qpos, tests, rows, j):
        goals = tests.goal[rows]
        return dp_execute(cfg, scene, engine, policy, qpos, goals, jax.random.fold_in(key, j))

    out = run_episodes(cfg, task, obj, n, seed, backend, run_batch)
    out["executions"] = np.array([ep.n_executions for ep in out["episodes"]])
    return out
