"""Every object loads in C MuJoCo and MJX; user objects by path; bad input gets a clear error."""

import mujoco
import pytest
from mujoco import mjx

from symjax.sim.objects import NOVEL, SEEN, ObjectError, resolve_object
from symjax.sim.scene import SceneError, build_scene


@pytest.mark.parametrize("name", SEEN + NOVEL)
def test_every_object_scene_loads_in_c_and_mjx(name):
    scene = build_scene(name)
    d = mujoco.MjData(scene.m)
    d.qpos[:] = scene.home_qpos([0.6, 0.0])
    mujoco.mj_forward(scene.m, d)
    assert scene.m.nu == 8
    assert {"wrist_force", "touch_left", "touch_right", "object_pos"} <= set(scene.sensors)
    mjx.put_model(scene.m, impl="jax")
    # the object rests on the table: its lowest point is at z = 0
    assert scene.rest_z > 0 and scene.half_extent[2] > 0


def test_stacking_target_has_the_requested_height():
    scene = build_scene("cube", target_height=0.1)
    g = scene.m.geom("tgt_target_geom")
    assert g.size[2] == pytest.approx(0.05)
    mjx.put_model(scene.m, impl="jax")
    with pytest.raises(SceneError, match="target height"):
        build_scene("cube", target_height=2.0)


def test_block_orientations_differ():
    hx = build_scene("block_x").half_extent
    hy = build_scene("block_y").half_extent
    hz = build_scene("block_z").half_extent
    assert hx[0] > 0.07 and hx[1] < 0.03
    assert hy[1] > 0.07 and hy[0] < 0.03
    assert hz[2] > 0.07 and max(hz[:2]) < 0.03


def test_unknown_object_lists_the_known_ones():
    with pytest.raises(ObjectError) as err:
        resolve_object("teapot")
    for name in SEEN + NOVEL:
        assert name in str(err.value)


def _write(tmp_path, body: str, name="thing.xml"):
    path = tmp_path / name
    path.write_text(f"<mujoco><worldbody>{body}</worldbody></mujoco>")
    return path


def test_user_object_by_path(tmp_path):
    path = _write(
        tmp_path,
        '<body name="puck"><freejoint/><geom type="box" size="0.03 0.03 0.01" mass="0.1"/></body>',
    )
    scene = build_scene(str(path))
    assert scene.name == "thing"
    assert scene.rest_z == pytest.approx(0.01)
    mjx.put_model(scene.m, impl="jax")


@pytest.mark.parametrize(
    "body, rule",
    [
        ('<body><geom type="box" size="0.03 0.03 0.01" mass="0.1"/></body>', "freejoint"),
        (
            '<body><freejoint/><geom type="cylinder" size="0.03 0.03" mass="0.1"/></body>',
            "cylinder",
        ),
        ('<body><freejoint/><geom type="box" size="0.03 0.03 0.01"/></body>', "mass"),
        (
            '<body><freejoint/><geom type="sphere" size="0.03" mass="1"/></body><body><freejoint/>'
            '<geom type="sphere" size="0.03" mass="1"/></body>',
            "exactly one body",
        ),
    ],
)
def test_user_object_rules(tmp_path, body, rule):
    with pytest.raises(ObjectError, match=rule):
        resolve_object(str(_write(tmp_path, body)))


def test_malformed_mjcf(tmp_path):
    path = tmp_path / "broken.xml"
    path.write_text("<mujoco><worldbody><body>")
    with pytest.raises(ObjectError, match="malformed MJCF"):
        resolve_object(str(path))
    with pytest.raises(ObjectError, match="does not exist"):
        resolve_object(str(tmp_path / "missing.xml"))
