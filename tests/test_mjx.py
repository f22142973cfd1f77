"""MJX (impl jax) and C MuJoCo agree on the same control tensors; MJX depth equals C depth."""

import numpy as np
import pytest
from conftest import pick

from symjax.sim.backends import CpuEngine, MjxEngine
from symjax.sim.explore import plan_interactions, row_seeds
from symjax.sim.primitives import PICK_X, PUSH
from symjax.sim.recorder import readings
from symjax.sim.scene import build_scene

POS_TOL_M = 0.01  # object trajectories within 1 cm at every control point
# block_z's push: the 15 cm block slides 20 cm on its 5 cm footprint under flat pads, where its
# yaw is neutral, so float32 (MJX) and float64 (C) part by a slowly growing sideways drift (about
# 1 cm by the push's end, 20 % of the block's width) while the cube's push and both grasps stay
# within about 1 mm
TALL_PUSH_TOL_M = 0.02
FORCE_TOL_N = 2.0  # mean |wrist force difference| over the run (impacts spike briefly)
CONTACT_AGREE = 0.9  # fraction of control points with the same pad contact reading


def _push_and_grasp(scenes, sim_cfg, n_points):
    """A push and an X grasp of each scene (its first n_points control points), scene after scene
    -> qpos [2S, nq], ctrl [2S, n_points, 7], which [2S]."""
    qpos, ctrl = [], []
    for j, scene in enumerate(scenes):
        plan = plan_interactions(scene, sim_cfg, row_seeds(0, j, 0, 8))
        idx = [pick(plan, PUSH), pick(plan, PICK_X)]
        qpos.append(plan["qpos0"][idx])
        ctrl.append(plan["ctrl"][idx][:, :n_points])
    return np.concatenate(qpos), np.concatenate(ctrl), np.repeat(np.arange(len(scenes)), 2)


def _compare(sim_cfg, n_points):
    """A push and a grasp of the cube and of block_z, run by one MJX engine over both scenes
    (one compiled rollout, the blocks' arrays stacked), against C MuJoCo on each scene."""
    scenes = [build_scene("cube"), build_scene("block_z")]
    qpos, ctrl, which = _push_and_grasp(scenes, sim_cfg, n_points)
    order = [2, 3, 0, 1]  # rows of the two scenes interleaved: block_z first
    qpos, ctrl, which = qpos[order], ctrl[order], which[order]
    engine = MjxEngine(scenes, sim_cfg.n_sub)
    assert engine.groups == [[0, 1]]
    sens = engine.run(qpos, ctrl, which).sensordata
    c = CpuEngine(scenes, sim_cfg.n_sub).run(qpos, ctrl, which).sensordata
    return readings(scenes[0], c, 0.5), readings(scenes[0], sens, 0.5)


def _assert_agree(c, m, tall_pushes=()):
    """Rows `tall_pushes` (pushes of block_z) within TALL_PUSH_TOL_M, the others POS_TOL_M."""
    gap = np.abs(c["positions"] - m["positions"]).max(axis=(1, 2))
    tol = np.where(np.isin(np.arange(len(gap)), tall_pushes), TALL_PUSH_TOL_M, POS_TOL_M)
    assert np.all(gap < tol), gap
    assert np.abs(c["force"] - m["force"]).mean() < FORCE_TOL_N
    assert (c["contact"] == m["contact"]).mean() >= CONTACT_AGREE
    assert np.isfinite(m["positions"]).all() and np.isfinite(m["force"]).all()


def test_mjx_and_c_agree_on_a_push_and_a_grasp(sim_cfg):
    # 36 of 50 control points: the push is over and the grasped cube is in the air
    c, m = _compare(sim_cfg, 36)
    _assert_agree(c, m, tall_pushes=(0,))  # rows: block_z's push and grasp, then the cube's
    for grasp in (1, 3):  # MJX lifted block_z and the cube too
        assert m["positions"][grasp, -1, 2] - m["positions"][grasp, 0, 2] > 0.04
        assert m["contact"][grasp, -1, 0] == 1.0
    assert m["positions"][:2, 0, 2].min() > 0.07 > m["positions"][2:, 0, 2].max()


@pytest.mark.slow
def test_mjx_and_c_agree_over_whole_primitives(sim_cfg):
    c, m = _compare(sim_cfg, sim_cfg.T)
    _assert_agree(c, m, tall_pushes=(0,))


@pytest.mark.slow
def test_mjx_warp_and_c_agree_on_a_push_and_a_grasp(sim_cfg):
    """backend mjx-warp (MuJoCo Warp kernels; needs warp-lang) against C MuJoCo, cube and ball
    in one engine (one rollout each, batch padded to a power of two)."""
    pytest.importorskip("warp")
    from symjax.sim.backends import make_engine

    scenes = [build_scene("cube"), build_scene("ball")]
    qpos, ctrl, which = (x[:3] for x in _push_and_grasp(scenes, sim_cfg, 36))
    engine = make_engine(scenes, sim_cfg.n_sub, "mjx-warp")
    assert engine.groups == [[0], [1]]
    sens = engine.run(qpos, ctrl, which).sensordata  # 3 rows: padded to 2 + 1
    c = CpuEngine(scenes, sim_cfg.n_sub).run(qpos, ctrl, which).sensordata
    c, m = readings(scenes[0], c, 0.5), readings(scenes[0], sens, 0.5)
    _assert_agree(c, m)
    assert m["positions"][1, -1, 2] - m["positions"][1, 0, 2] > 0.04  # lifted the cube


def test_warp_overflow_bits_refuse_the_batch_and_iteration_limits_do_not():
    """A world that overflowed a MuJoCo Warp buffer lost contacts: the batch is refused, naming
    the buffer; reaching the solver's iteration limits (bits 9, 10) is normal."""
    from symjax.sim.engine_mjx import BackendError, _check_overflow

    _check_overflow(np.array([0, 1 << 9, (1 << 9) | (1 << 10)], np.int32))
    with pytest.raises(BackendError, match=r"convex collision calls \(naccdmax\).* 1 of 3 worlds"):
        _check_overflow(np.array([0, (1 << 4) | (1 << 9), 1 << 10], np.int32))
    with pytest.raises(BackendError, match=r"constraint rows.*contacts \(naconmax\).* 2 of 2"):
        _check_overflow(np.array([1, 1 << 3], np.int32))


def test_unknown_warp_graph_mode_is_refused_by_name():
    from symjax.sim.backends import BackendError, MjxEngine

    with pytest.raises(BackendError, match=r"unknown Warp graph mode 'GRAPH'.*WARP_STAGED"):
        MjxEngine(build_scene("cube"), 10, impl="warp", warp_graph="GRAPH")
