"""UR10e forward kinematics (DH) and damped-least-squares tool IK, pure JAX and vmappable."""

from __future__ import annotations

import jax
import jax.numpy as jnp

# UR10e DH parameters (Universal Robots' published values). mjcf/ur10e_gripper.xml reproduces this
# chain exactly: its `flange` body frame is the DH frame 6 in world coordinates (base at the
# origin).
DH_D = (0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655)
DH_A = (0.0, -0.6127, -0.57155, 0.0, 0.0, 0.0)
DH_ALPHA = (jnp.pi / 2, 0.0, 0.0, jnp.pi / 2, -jnp.pi / 2, 0.0)
TCP_OFFSET = 0.097  # flange -> point between the finger pads, along the tool axis (m)


def _dh(theta: jax.Array, d: float, a: float, alpha: float) -> jax.Array:
    ct, st = jnp.cos(theta), jnp.sin(theta)
    ca, sa = jnp.cos(alpha), jnp.sin(alpha)
    return jnp.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def flange_pose(q: jax.Array) -> jax.Array:
    """Homogeneous flange pose in the world frame. q: [6] rad -> [4, 4]."""
    pose = jnp.eye(4)
    for i in range(6):
        pose = pose @ _dh(q[i], DH_D[i], DH_A[i], DH_ALPHA[i])
    return pose


def tcp_pose(q: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Tool-centre-point position [3] and rotation [3, 3] (z = tool axis) for joints q [6]."""
    pose = flange_pose(q)
    rot = pose[:3, :3]
    return pose[:3, 3] + TCP_OFFSET * rot[:, 2], rot


def tool_down_rotation(yaw: jax.Array) -> jax.Array:
    """Rotation of a tool pointing straight down whose finger axis (local y) is at `yaw` from
    world y.

    yaw = 0 closes the fingers along world y: the pads lie along x (the X-aligned grasp).
    """
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    y = jnp.array([-s, c, 0.0])
    z = jnp.array([0.0, 0.0, -1.0])
    x = jnp.cross(y, z)
    return jnp.stack([x, y, z], axis=1)


def pose_error(q: jax.Array, pos: jax.Array, rot: jax.Array) -> jax.Array:
    """6-vector error (position m, orientation rad-ish) of the TCP at q from the target pose."""
    p, r = tcp_pose(q)
    rot_err = 0.5 * jnp.sum(jnp.cross(r.T, rot.T), axis=0)
    return jnp.concatenate([pos - p, rot_err])


def solve_ik(
    q0: jax.Array, pos: jax.Array, rot: jax.Array, iters: int = 30, damping: float = 1e-3
) -> tuple[jax.Array, jax.Array]:
    """Damped least squares from q0 [6] to the TCP pose (pos [3], rot [3, 3]).

    Returns (q [6], residual position error [] in m). Fixed iteration count, so it jits and vmaps.
    """

    def body(_, q):
        err = pose_error(q, pos, rot)
        jac = -jax.jacfwd(pose_error)(q, pos, rot)  # d(tcp)/dq
        jjt = jac @ jac.T + damping**2 * jnp.eye(6)
        step = jac.T @ jnp.linalg.solve(jjt, err)
        step = jnp.clip(step, -0.5, 0.5)  # keep far-away starts on the same branch
        return q + step

    q = jax.lax.fori_loop(0, iters, body, q0)
    return q, jnp.linalg.norm(pose_error(q, pos, rot)[:3])


def track_ik(
    q0: jax.Array, pos: jax.Array, yaw: jax.Array, iters: int = 30
) -> tuple[jax.Array, jax.Array]:
    """IK along a tool path, warm-starting each point from the last. pos [T, 3], yaw [T] ->
    q [T, 6], residual [T] (m)."""

    def step(q, target):
        p, y = target
        q_new, res = solve_ik(q, p, tool_down_rotation(y), iters=iters)
        return q_new, (q_new, res)

    _, (qs, res) = jax.lax.scan(step, q0, (pos, yaw))
    return qs, res
