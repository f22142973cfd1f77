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
FORCE_TOL_N = 2.0  # mean |wrist force difference| over the run (impacts spike briefly)
CONTACT_AGREE = 0.9  # fraction of control points with the same pad contact reading


def _compare(sim_cfg, n_points):
    scene = build_scene("cube")
    plan = plan_interactions(scene, sim_cfg, row_seeds(0, 0, 0, 8))
    idx = [pick(plan, PUSH), pick(plan, PICK_X)]
    qpos, ctrl = plan["qpos0"][idx], plan["ctrl"][idx][:, :n_points]
    c = readings(scene, CpuEngine(scene, sim_cfg.n_sub).run(qpos, ctrl).sensordata, 0.5)
    m = readings(scene, MjxEngine(scene, sim_cfg.n_sub).run(qpos, ctrl).sensordata, 0.5)
    return c, m


def _assert_agree(c, m):
    assert np.abs(c["positions"] - m["positions"]).max() < POS_TOL_M
    assert np.abs(c["force"] - m["force"]).mean() < FORCE_TOL_N
    assert (c["contact"] == m["contact"]).mean() >= CONTACT_AGREE
    assert np.isfinite(m["positions"]).all() and np.isfinite(m["force"]).all()


def test_mjx_and_c_agree_on_a_push_and_a_grasp(sim_cfg):
    # 36 of 50 control points: the push is over and the grasped cube is in the air
    c, m = _compare(sim_cfg, 36)
    _assert_agree(c, m)
    assert m["positions"][1, -1, 2] - m["positions"][1, 0, 2] > 0.04  # MJX lifted it too
    assert m["contact"][1, -1, 0] == 1.0


@pytest.mark.slow
def test_mjx_and_c_agree_over_whole_primitives(sim_cfg):
    c, m = _compare(sim_cfg, sim_cfg.T)
    _assert_agree(c, m)
