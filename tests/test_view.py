"""`symjax view`: headless it says so in one line, names `symjax render` and exits 2 before
loading anything; it takes plan's flags; the replayed trajectory is each step's run again."""

import os
import subprocess

import numpy as np

from symjax.sim.scene import HOME_CTRL, build_scene


def _headless_env(**extra) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.pop("MUJOCO_GL", None)
    return env | extra


def test_headless_view_says_so_and_exits_2(tmp_path):
    # the agent folder does not exist: the display is checked before anything loads
    cmd = ["symjax", "view", "--agent", str(tmp_path / "none"), "--out", str(tmp_path / "out")]
    for env, why in (
        (_headless_env(), "no display"),
        (_headless_env(DISPLAY=":0", MUJOCO_GL="egl"), "MUJOCO_GL=egl is headless"),
    ):
        r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
        assert r.returncode == 2, r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("symjax view: error: " + why)
        assert "`symjax render`" in lines[0] and r.stdout == ""


def test_view_takes_plans_flags():
    from symjax.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command").choices
    assert set(sub["view"]._option_string_actions) == set(sub["plan"]._option_string_actions)


def test_trajectory_is_every_step_run_again():
    from symjax.render import replay
    from symjax.viewer import trajectory

    scene = build_scene("cube")
    q0 = scene.home_qpos([0.6, 0.1])
    q1 = scene.home_qpos([0.7, -0.1])
    ctrl = np.tile(HOME_CTRL, (6, 1)).astype(np.float64)
    ctrl[:, 0] += np.linspace(0, 0.5, 6)
    qs = trajectory(scene, [q0, q1], [ctrl, ctrl[:4]], n_sub=5)
    assert qs.shape == (7 + 5, scene.m.nq)  # the start and every control point of each step
    np.testing.assert_array_equal(qs[0], q0)
    np.testing.assert_array_equal(qs[7], q1)  # the second step from its own start
    np.testing.assert_array_equal(qs[:7], replay(scene, q0, ctrl, 5))
    still = trajectory(scene, [q0], [], n_sub=5)  # nothing executed: the start alone
    assert still.shape == (1, scene.m.nq)
