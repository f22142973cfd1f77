"""The seeded tests: Task 2's target block never starts against the object."""

import mujoco
import numpy as np
import pytest

from symjax.act.tasks import CLEARANCE, TARGET_HALF, make_tests, obstacle_half, task2_tests
from symjax.config import get_config
from symjax.sim.scene import build_scene

# long and wide objects, whose footprints reached the target at 10 cm when it was drawn as a point
OBJECTS = ("block_x", "block_y", "torus", "t_block")


@pytest.mark.parametrize("obj", OBJECTS)
def test_task2_starts_clear_of_the_target_and_outside_the_planners_obstacle(obj):
    cfg = get_config("quick")
    scene = build_scene(obj)
    tests = make_tests(cfg, 2, 100, 0, scene)
    gap = np.abs(tests.start - tests.target_xy)
    # the planner's obstacle: the target grown by the object's half size and the clearance
    assert np.all(np.any(gap >= obstacle_half(scene.half_extent), axis=1))
    # so the footprints are CLEARANCE apart on some axis
    room = gap - TARGET_HALF - scene.half_extent[:2]
    assert np.all(room.max(axis=1) >= CLEARANCE - 1e-12)
    # and drawn as a point (the old draw), some of these tests overlapped: the rule is not idle
    point = task2_tests(cfg, 100, 0, scene.rest_z)
    assert np.any(np.all(np.abs(point.start - point.target_xy) < obstacle_half(scene.half_extent),
                         axis=1))  # fmt: skip


@pytest.mark.parametrize("obj", ("block_x", "torus"))
def test_task2_start_states_have_no_contact_between_object_and_target(obj):
    """In the simulator itself: at no test's start does the object touch the target, where
    drawn as a point (the old draw) some did."""
    cfg = get_config("quick")
    base = build_scene(obj)
    new, point = make_tests(cfg, 2, 100, 0, base), task2_tests(cfg, 100, 0, base.rest_z)
    assert _touching(obj, new) == 0
    assert _touching(obj, point) > 0


def _touching(obj: str, tests) -> int:
    """How many of `tests` start with the object in contact with the target block."""
    n = 0
    for h in sorted(set(tests.target_height.tolist())):
        scene = build_scene(obj, h)
        d = mujoco.MjData(scene.m)
        pair = frozenset(_body_of(scene, q) for q in (scene.obj_qpos, scene.target_qpos))
        for i in np.nonzero(tests.target_height == h)[0]:
            d.qpos[:] = scene.home_qpos(tests.start[i], tests.target_xy[i])
            mujoco.mj_forward(scene.m, d)
            bodies = (frozenset(scene.m.geom_bodyid[[c.geom1, c.geom2]].tolist())
                      for c in d.contact[: d.ncon])  # fmt: skip
            n += pair in set(bodies)
    return n


def _body_of(scene, qpos_adr: int) -> int:
    """The body of the free joint at qpos address qpos_adr (the object's or the target's)."""
    return int(scene.m.jnt_bodyid[np.nonzero(scene.m.jnt_qposadr == qpos_adr)[0][0]])


def test_a_point_object_and_the_cube_keep_their_tests():
    """Objects that never reached the target keep the same tests as before the rule."""
    cfg = get_config("quick")
    for obj in ("cube", "block_z"):
        scene = build_scene(obj)
        new, old = make_tests(cfg, 2, 100, 0, scene), task2_tests(cfg, 100, 0, scene.rest_z)
        assert np.array_equal(new.start, old.start) and np.array_equal(new.target_xy,
                                                                        old.target_xy)  # fmt: skip
