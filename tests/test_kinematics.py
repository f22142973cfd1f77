"""The MJCF arm is the UR10e DH chain; IK reaches tool poses over the workspace."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from symjax.sim.kinematics import flange_pose, solve_ik, tcp_pose, tool_down_rotation
from symjax.sim.scene import Q_HOME, build_scene


def test_mjcf_fk_equals_dh_fk():
    scene = build_scene("cube")
    m, d = scene.m, mujoco.MjData(scene.m)
    fk = jax.jit(flange_pose)
    tcp = jax.jit(tcp_pose)
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 6)
        d.qpos[:6] = q
        mujoco.mj_kinematics(m, d)
        with jax.enable_x64(True):
            pose = np.asarray(fk(jnp.asarray(q, jnp.float64)))
            p_tcp, _ = tcp(jnp.asarray(q, jnp.float64))
        np.testing.assert_allclose(d.xpos[m.body("flange").id], pose[:3, 3], atol=1e-6)
        np.testing.assert_allclose(
            d.xmat[m.body("flange").id].reshape(3, 3), pose[:3, :3], atol=1e-6
        )
        np.testing.assert_allclose(d.site_xpos[m.site("tcp").id], np.asarray(p_tcp), atol=1e-6)


def test_ik_reaches_tool_poses_over_the_workspace():
    solve = jax.jit(jax.vmap(solve_ik, in_axes=(None, 0, 0)))
    rng = np.random.default_rng(1)
    n = 64
    pos = np.stack(
        [rng.uniform(0.3, 1.0, n), rng.uniform(-0.45, 0.45, n), rng.uniform(0.05, 0.4, n)], 1
    )
    yaw = rng.uniform(-np.pi / 2, np.pi / 2, n)
    rot = jax.vmap(tool_down_rotation)(jnp.asarray(yaw))
    q, res = solve(jnp.asarray(Q_HOME), jnp.asarray(pos, jnp.float32), rot)
    assert float(res.max()) < 1e-4
    p, r = jax.vmap(tcp_pose)(q)
    np.testing.assert_allclose(np.asarray(r[:, :, 2]), np.tile([0, 0, -1.0], (n, 1)), atol=1e-3)
    np.testing.assert_allclose(np.asarray(p), pos, atol=1e-4)


def test_tool_down_rotation_yaw_convention():
    r = np.asarray(tool_down_rotation(jnp.asarray(0.0)))
    np.testing.assert_allclose(r[:, 1], [0, 1, 0], atol=1e-7)  # fingers close along world y
    r = np.asarray(tool_down_rotation(jnp.asarray(np.pi / 2)))
    np.testing.assert_allclose(r[:, 1], [-1, 0, 0], atol=1e-7)
    assert np.isclose(np.linalg.det(r), 1.0)
