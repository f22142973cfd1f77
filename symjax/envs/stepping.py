"""The control interface of a task episode, batched over B scenes: chunks of joint targets with
the physics state carried between them, the epilogue that ends an execution, the arm put home.

One execution starts with the arm at home at rest (`at_home`: the object and the target block
where the last execution left them, no velocity, no solver warm start, the home command as the
last command), then takes chunks of control points (`run_chunk`): each starts from the previous
chunk's final qpos, qvel and solver warm start, and its first control interval ramps from the
previous chunk's last command (symjax.sim.backends), so a primitive sent in chunks follows the one
run's trajectory. `release` runs the epilogue the planner's partial executions end with (open,
lift straight up, settle; symjax.sim.primitives.partial_execution) from the last command.

Both the Gymnasium environment (symjax.envs.task_env, B = 1) and the Diffusion Policy's task
execution (symjax.baselines.dp_tasks, all tests of a scene at once) step through these functions.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from symjax.act.execute import _partial_fn
from symjax.sim.backends import Rollout
from symjax.sim.scene import HOME_CTRL, Scene


@dataclasses.dataclass(frozen=True)
class Carry:
    """The physics state one chunk hands to the next, for B scenes."""

    qpos: np.ndarray  # [B, nq]
    qvel: np.ndarray | None  # [B, nv]; None: at rest
    warm: np.ndarray | None  # [B, nv] the constraint solver's warm start; None: none
    prev: np.ndarray  # [B, 7] float32, the last command sent
    executed: tuple = ()  # the chunks [B, n, 7] sent since the arm was last put home

    @property
    def points(self) -> int:
        """Control points sent since the arm was last put home."""
        return sum(c.shape[1] for c in self.executed)


def home_start(scene: Scene, qpos: np.ndarray) -> np.ndarray:
    """qpos [B, nq]: the arm at home, gripper open, the object (and target block) as in qpos."""
    q, tq = scene.obj_qpos, scene.target_qpos
    start = np.tile(scene.home_qpos(), (len(qpos), 1))
    start[:, q : q + 7] = qpos[:, q : q + 7]
    if tq is not None:
        start[:, tq : tq + 7] = qpos[:, tq : tq + 7]
    return start


def at_rest(qpos: np.ndarray) -> Carry:
    """The state of scenes at rest in qpos [B, nq], the home command the last one sent."""
    qpos = np.asarray(qpos, np.float64)
    return Carry(qpos, None, None, np.broadcast_to(HOME_CTRL, (len(qpos), 7)).astype(np.float32))


def at_home(scene: Scene, qpos: np.ndarray) -> Carry:
    """The state an execution starts from: home_start(qpos) at rest."""
    return at_rest(home_start(scene, np.asarray(qpos, np.float64)))


def run_chunk(engine, carry: Carry, chunk: np.ndarray) -> tuple[Carry, Rollout]:
    """Execute chunk [B, n, 7] (float32 joint targets: 6 arm joints in rad, the gripper's finger
    in m) from `carry`. -> (the carry after it, the engine's Rollout: sensordata [B, n, ns] at the
    chunk's control points, final qpos [B, nq], qvel, warm start)."""
    chunk = np.asarray(chunk, np.float32)
    roll = engine.run(
        carry.qpos, chunk, qvel=carry.qvel, prev_ctrl=carry.prev, warmstart=carry.warm
    )
    out = Carry(roll.qpos, roll.qvel, roll.qacc_warmstart, chunk[:, -1], carry.executed + (chunk,))
    return out, roll


def epilogue(carry: Carry, n_epilogue: int) -> np.ndarray:
    """The epilogue [B, n_epilogue, 7] that follows the chunks sent since home: open the gripper,
    lift the tool straight up and hold, from the last command (the planner's partial execution at
    t = every point sent)."""
    ctrl = np.concatenate(carry.executed, axis=1)
    L = ctrl.shape[1]
    return np.array(_partial_fn(n_epilogue)(ctrl, np.full(len(ctrl), L, np.int32))[:, L:])


def release(
    engine, carry: Carry, n_epilogue: int, active: np.ndarray | None = None
) -> tuple[Carry, Rollout]:
    """Run the epilogue from `carry` (rows not `active` [B] bool hold the home pose instead).
    -> (carry, Rollout) as run_chunk."""
    epi = epilogue(carry, n_epilogue)
    if active is not None:
        epi[~np.asarray(active)] = HOME_CTRL
    return run_chunk(engine, carry, epi)
