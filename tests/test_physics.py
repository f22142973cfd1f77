"""The exploration primitives do what the paper says on the C MuJoCo backend (grasp affordances)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from symjax.data.stats import interaction_outcomes
from symjax.sim.backends import BackendError, CpuEngine, expand_ctrl
from symjax.sim.primitives import PICK_X, PICK_Y, PUSH, primitive_trajectory
from symjax.sim.recorder import effects, readings
from symjax.sim.scene import build_scene

KEY_DIRS = np.array([0.3, 2.0, 3.6, 5.2])  # push / carry directions tried (rad)


def simulate_cpu(scene, qpos, ctrl, n_sub):
    """ctrl [B, T, 7] from qpos [B, nq] on the C MuJoCo engine, as collection runs it."""
    engine = CpuEngine(scene, n_sub)
    try:
        return engine.run(qpos, ctrl)
    finally:
        engine.close()


def run(name, primitive, sim_cfg, directions=KEY_DIRS, lift=0.12, xy=(0.65, 0.0)):
    """One interaction per direction on the C backend -> (scene, readings, params [B, K])."""
    scene = build_scene(name)
    pos = jnp.array([xy[0], xy[1], scene.rest_z])
    traj = jax.jit(
        jax.vmap(primitive_trajectory, in_axes=(None, None, None, 0, None, None)), static_argnums=5
    )
    ctrl, params = traj(
        pos, jnp.asarray(scene.half_extent), primitive, jnp.asarray(directions), lift, sim_cfg.T
    )
    ctrl, params = np.asarray(ctrl), np.asarray(params)
    qpos = np.stack([scene.home_qpos(np.asarray(pos))] * len(ctrl))
    roll = simulate_cpu(scene, qpos, ctrl, sim_cfg.n_sub)
    return scene, readings(scene, roll.sensordata, sim_cfg.contact_threshold), params


def test_push_moves_the_cube_20cm_in_the_commanded_direction(sim_cfg):
    _, rec, params = run("cube", PUSH, sim_cfg)
    disp = rec["positions"][:, -1, :2] - rec["positions"][:, 0, :2]
    dist = np.linalg.norm(disp, axis=1)
    np.testing.assert_allclose(dist, 0.20, atol=0.03)
    want = np.stack([np.cos(params[:, 0]), np.sin(params[:, 0])], 1)
    cos = np.sum(disp / dist[:, None] * want, axis=1)
    assert cos.min() > np.cos(np.deg2rad(10))
    assert np.abs(rec["positions"][:, :, 2].max(1) - rec["positions"][:, 0, 2]).max() < 0.01


def _up_in_body(quat: np.ndarray) -> np.ndarray:
    """World up in body coordinates [B, 3] (the third row of each rotation), so a turn about the
    vertical leaves it unchanged and only tipping moves it."""
    w, x, y, z = quat.T
    return np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], 1)


def test_pushes_leave_the_tall_block_standing(sim_cfg):
    """block_z (15 cm tall, 5 cm across) pushed in 12 directions: the tool passes over it above
    its top and backs off before lifting, so it is not dragged over on the way in or out. A tip
    is a turn of 90 degrees; 30 separates it from the few degrees a push rocks the block."""
    scene = build_scene("block_z")
    dirs = np.linspace(0, 2 * np.pi, 12, endpoint=False) + 0.1
    pos = jnp.array([0.65, 0.0, scene.rest_z])
    traj = jax.vmap(primitive_trajectory, in_axes=(None, None, None, 0, None, None))
    ctrl, _ = traj(pos, jnp.asarray(scene.half_extent), PUSH, jnp.asarray(dirs), 0.12, sim_cfg.T)
    qpos = np.stack([scene.home_qpos(np.asarray(pos))] * len(dirs))
    roll = simulate_cpu(scene, qpos, np.asarray(ctrl), sim_cfg.n_sub)
    q = scene.obj_qpos
    cos = np.sum(_up_in_body(qpos[:, q + 3 : q + 7]) * _up_in_body(roll.qpos[:, q + 3 : q + 7]), 1)
    tilt = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    assert (tilt > 30).sum() <= 1, tilt.round(0)
    moved = np.linalg.norm(roll.qpos[:, q : q + 2] - qpos[:, q : q + 2], axis=1)
    assert np.median(moved) > 0.15  # and it was pushed


@pytest.mark.parametrize(
    "name, grasp, lifts",
    [
        ("cube", PICK_X, True),
        ("cube", PICK_Y, True),
        ("ball", PICK_X, True),
        ("block_z", PICK_Y, True),
        ("block_z", PICK_X, True),
        ("block_x", PICK_X, True),
        ("block_x", PICK_Y, False),
        ("block_y", PICK_Y, True),
        ("block_y", PICK_X, False),
    ],
)
def test_grasp_affordances(name, grasp, lifts, sim_cfg):
    _, rec, params = run(name, grasp, sim_cfg, directions=KEY_DIRS[:2])
    out = interaction_outcomes(rec["positions"])
    assert out["lifted"].all() == lifts and out["lifted"].any() == lifts
    if lifts:  # carried 20 cm and dropped there
        np.testing.assert_allclose(out["displacement"], 0.20, atol=0.03)
        rise = rec["positions"][:, :, 2].max(1) - rec["positions"][:, 0, 2]
        np.testing.assert_allclose(rise, params[:, 1], atol=0.02)  # lifted to the sampled height
    else:
        assert (out["displacement"] < 0.03).all()


def test_wrist_force_reads_the_held_weight_and_touch_only_while_gripping(sim_cfg):
    scene, rec, _ = run("block_x", PICK_X, sim_cfg, directions=KEY_DIRS[:1])
    z = rec["positions"][0, :, 2] - rec["positions"][0, 0, 2]
    contact = rec["contact"][0, :, 0]
    falling = np.append(np.diff(z) < -0.005, False)
    held = (z > 0.04) & ~falling  # clearly in the air and not dropping
    assert held.sum() >= 5
    assert (contact[held] == 1.0).all()  # both pads on the object whenever it is in the air
    assert (contact[:10] == 0).all() and contact[-1] == 0  # nothing at home or after the drop
    # force along the tool axis: the gripper alone at home vs gripper + 0.15 kg block in the air
    mass = scene.m.body_mass[scene.m.body("obj_block").id]
    f_home = rec["force"][0, 1, 2]
    f_held = np.median(rec["force"][0, held, 2])
    assert f_held - f_home == pytest.approx(-9.81 * mass, abs=0.35)


def test_effects_are_relative_to_the_first_control_point(sim_cfg):
    _, rec, _ = run("cube", PUSH, sim_cfg, directions=KEY_DIRS[:1])
    e = effects(rec)
    assert e.shape == (1, sim_cfg.T, 7)
    assert np.all(e[:, 0] == 0)
    np.testing.assert_allclose(e[:, :, :3], rec["positions"] - rec["positions"][:, :1], atol=1e-6)


def test_expand_ctrl_ramps_between_points_and_drives_both_fingers():
    ctrl = np.zeros((3, 7), np.float32)
    ctrl[1] = 1.0
    ctrl[2, 6] = 0.05
    steps = expand_ctrl(ctrl, 4)
    assert steps.shape == (12, 8)
    np.testing.assert_allclose(steps[:4, 0], 0.0)
    np.testing.assert_allclose(steps[4:8, 0], [0.25, 0.5, 0.75, 1.0])
    np.testing.assert_allclose(steps[:, 6], steps[:, 7])
    np.testing.assert_allclose(np.asarray(expand_ctrl(jnp.asarray(ctrl), 4, xp=jnp)), steps)


def test_engine_rejects_wrong_shapes(sim_cfg):
    scene = build_scene("cube")
    eng = CpuEngine(scene, sim_cfg.n_sub, nthread=1)
    with pytest.raises(BackendError, match=r"ctrl must be \[B=1, T, 7\]"):
        eng.run(scene.home_qpos([0.6, 0])[None], np.zeros((1, 5, 6)))
    with pytest.raises(BackendError, match="qpos"):
        eng.run(np.zeros((1, 3)), np.zeros((1, 5, 7)))
    with pytest.raises(BackendError, match="NaN"):
        eng.run(scene.home_qpos([0.6, 0])[None], np.full((1, 5, 7), np.nan))


def test_one_engine_runs_rows_of_several_scenes_as_each_alone(sim_cfg):
    """CpuEngine over several scenes (a model per row, chunked) gives each row exactly what an
    engine of its scene alone gives; `which` is checked."""
    from symjax.sim.explore import plan_interactions, row_seeds

    scenes = [build_scene(o) for o in ("cube", "ball", "block_z")]
    plans = [plan_interactions(s, sim_cfg, row_seeds(0, j, 0, 2)) for j, s in enumerate(scenes)]
    order = np.array([3, 0, 5, 1, 4, 2])  # rows of the scenes interleaved
    qpos = np.concatenate([p["qpos0"] for p in plans])[order]
    ctrl = np.concatenate([p["ctrl"][:, :4] for p in plans])[order]
    which = np.repeat(np.arange(3), 2)[order]
    eng = CpuEngine(scenes, sim_cfg.n_sub, nthread=2, chunk=4)
    got = eng.run(qpos, ctrl, which)
    for i, w in enumerate(which):
        alone = CpuEngine(scenes[w], sim_cfg.n_sub, nthread=1).run(qpos[i : i + 1], ctrl[i : i + 1])
        np.testing.assert_array_equal(got.sensordata[i], alone.sensordata[0])
        np.testing.assert_array_equal(got.qpos[i], alone.qpos[0])
    assert got.qpos[which == 2, 10].min() > 0.07  # block_z stands 15 cm tall: it was block_z
    with pytest.raises(BackendError, match="outside the engine's 3 scenes"):
        eng.run(qpos, ctrl, np.full(6, 3))
    with pytest.raises(BackendError, match="which must be"):
        eng.run(qpos, ctrl, which[:2])
    with pytest.raises(BackendError, match="cannot share an engine"):
        CpuEngine([scenes[0], build_scene("cube", target_height=0.05)], sim_cfg.n_sub)


def test_partial_execution_stops_the_action_and_releases(sim_cfg):
    from symjax.sim.primitives import partial_execution

    scene = build_scene("cube")
    pos = jnp.array([0.65, 0.0, scene.rest_z])
    traj = jax.jit(primitive_trajectory, static_argnums=5)
    push, _ = traj(pos, jnp.asarray(scene.half_extent), PUSH, 0.0, 0.1, sim_cfg.T)
    pick, _ = traj(pos, jnp.asarray(scene.half_extent), PICK_X, 1.5, 0.15, sim_cfg.T)
    part = jax.jit(partial_execution, static_argnums=2)
    n_epi = 15
    ctrl = np.stack(
        [
            np.asarray(part(push, 26, n_epi)),
            np.asarray(part(push, sim_cfg.T, n_epi)),
            np.asarray(part(pick, 29, n_epi)),
        ]
    )
    assert ctrl.shape == (3, sim_cfg.T + n_epi, 7)
    np.testing.assert_array_equal(ctrl[0, :26], np.asarray(push)[:26])
    qpos = np.stack([scene.home_qpos(np.asarray(pos))] * 3)
    roll = simulate_cpu(scene, qpos, ctrl, sim_cfg.n_sub)
    rec = readings(scene, roll.sensordata, sim_cfg.contact_threshold)
    disp = np.linalg.norm(rec["positions"][:, -1, :2] - rec["positions"][:, 0, :2], axis=1)
    assert 0.04 < disp[0] < disp[1] - 0.05  # a push cut halfway moves the cube part of the way
    # the pick cut right after the lift: the epilogue opens the gripper, the cube drops back down
    assert rec["positions"][2, :, 2].max() - rec["positions"][2, 0, 2] > 0.1
    assert abs(rec["positions"][2, -1, 2] - rec["positions"][2, 0, 2]) < 0.01
    assert rec["contact"][:, -1, 0].max() == 0  # nothing held at the end
    tcp = scene.sensor(roll.sensordata, "tcp_pos")
    assert tcp[2, -1, 2] > tcp[2, 28, 2] + 0.1  # tool lifted straight up
    np.testing.assert_allclose(tcp[2, -1, :2], tcp[2, 28, :2], atol=0.01)
