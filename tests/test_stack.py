"""symjax.sim.stack: which scenes can share one compiled MJX rollout, and what is stacked."""

import numpy as np
import pytest
from mujoco import mjx

from symjax.sim import stack
from symjax.sim.scene import build_scene


@pytest.fixture(scope="module")
def models():
    names = ("cube", "ball", "block_x", "block_z")
    return names, [mjx.put_model(build_scene(o).m, impl="jax") for o in names]


def test_boxes_share_a_group_and_the_ball_does_not(models):
    _, mxs = models
    assert stack.groups(mxs) == [[0, 2, 3], [1]]


def test_stack_keeps_shared_arrays_and_selects_each_scenes_own(models):
    names, mxs = models
    boxes = [mxs[0], mxs[2], mxs[3]]
    model, stacked = stack.stack(boxes)
    assert stacked.geom_size is True and stacked.body_mass is True  # the object's differ
    assert stacked.actuator_gainprm is False and stacked.dof_damping is False  # robot: shared
    for k, mx in enumerate(boxes):
        got = stack.select(model, stacked, k)
        np.testing.assert_array_equal(np.asarray(got.geom_size), np.asarray(mx.geom_size))
        np.testing.assert_array_equal(np.asarray(got.body_inertia), np.asarray(mx.body_inertia))
    with pytest.raises(ValueError, match="differs from model 0 in structure"):
        stack.stack([mxs[0], mxs[1]])
