"""Videos: the replay is the cpu engine's run, GIFs have one frame per kept control point, no-GL
path prints its notice, and Episode records one ctrl per executed step."""

import dataclasses
import os
import subprocess
import sys

import numpy as np
import pytest

from symjax.act.execute import execute
from symjax.library import EffectLibrary
from symjax.render import gl_available, render_episode, replay
from symjax.sim.backends import CpuEngine, Rollout
from symjax.sim.scene import HOME_CTRL, build_scene

N_SUB = 10


def _swing(n_points: int, amount: float = 0.6) -> np.ndarray:
    """Scripted ctrl [P, 7]: the shoulder pans and lifts steadily away from home."""
    ctrl = np.tile(HOME_CTRL, (n_points, 1)).astype(np.float64)
    ctrl[:, 0] += np.linspace(0, amount, n_points)
    ctrl[:, 1] += np.linspace(0, amount / 2, n_points)
    return ctrl


def test_replay_is_the_cpu_engine_run():
    scene = build_scene("cube")
    q0, ctrl = scene.home_qpos([0.6, 0.1]), _swing(8)
    engine = CpuEngine(scene, N_SUB, nthread=1)
    try:
        roll = engine.run(q0[None], ctrl[None])
    finally:
        engine.close()
    qs = replay(scene, q0, ctrl, N_SUB, stride=3)  # points 0, 3, 6 and the last, 8
    assert qs.shape == (4, scene.m.nq)
    np.testing.assert_array_equal(qs[0], q0)
    np.testing.assert_allclose(qs[-1], roll.qpos[0], atol=1e-12)


def test_gif_has_one_frame_per_kept_point(tmp_path):
    if gl_available() is None:
        pytest.skip("no OpenGL for mujoco.Renderer here (tried egl, osmesa)")
    from PIL import Image

    scene = build_scene("cube")
    q0 = scene.home_qpos([0.6, 0.1])
    path = render_episode(
        scene,
        [q0, q0],
        [_swing(10), _swing(10, -0.6)],
        tmp_path / "v.gif",
        n_sub=N_SUB,
        size=(96, 128),
        stride=2,
        goal=np.array([0.7, -0.1, 0.03]),
    )
    with Image.open(path) as im:
        assert im.n_frames == 2 * 6  # points 0, 2, ..., 10 of each step
        frames = []
        for k in (0, 5):
            im.seek(k)
            frames.append(np.asarray(im.convert("RGB"), np.int16))
    assert frames[0].shape == (96, 128, 3) and frames[0].std() > 5
    assert np.abs(frames[0] - frames[1]).mean() > 0.5  # the arm moved


def test_outcome_is_captioned_on_the_last_step_and_held(tmp_path):
    if gl_available() is None:
        pytest.skip("no OpenGL for mujoco.Renderer here (tried egl, osmesa)")
    from PIL import Image

    scene = build_scene("cube")
    q0 = scene.home_qpos([0.6, 0.1])
    path = render_episode(
        scene, [q0, q0], [_swing(4), _swing(4, -0.6)], tmp_path / "v.gif", n_sub=N_SUB,
        size=(96, 160), stride=2, fps=10, outcome="missed: error 9.9 cm", ok=False, hold=0.5,
    )  # fmt: skip
    with Image.open(path) as im:
        assert im.n_frames == 2 * 3  # points 0, 2, 4 of each step (GIF merges the held frames)
        bands = []
        for k in (0, 3, 5):
            im.seek(k)
            bands.append(np.asarray(im.convert("RGB"), np.int16)[-15:])
        assert im.info["duration"] == 100 + 500  # the last one shows for another 0.5 s

    def caption(band):  # a black band with red (not-ok) text
        black = (band.max(axis=-1) < 30).mean()
        red = ((band[..., 0] > 180) & (band[..., 1] < 150) & (band[..., 2] < 150)).sum()
        return black > 0.6 and red > 20

    assert not caption(bands[0])  # the first step: no outcome yet
    assert caption(bands[1]) and caption(bands[2])


def test_no_gl_prints_the_notice_and_exits_0(tmp_path):
    # both headless backends refuse a PyOpenGL platform other than their own
    env = dict(os.environ, PYOPENGL_PLATFORM="none-such")
    env.pop("MUJOCO_GL", None)
    cmd = [sys.executable, "-m", "symjax.cli", "render", "--preset", "debug"]
    cmd += ["--agent", str(tmp_path / "missing"), "--out", str(tmp_path / "out")]
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "no OpenGL (tried egl, osmesa): videos skipped"
    assert not (tmp_path / "out" / "videos").exists()


class _Still:
    """Stand-in engine: the object stays where it is."""

    def __init__(self, scene):
        self.scene = scene

    def run(self, qpos, ctrl):
        return Rollout(np.zeros((len(qpos), ctrl.shape[1], 1)), np.array(qpos), qpos[:, :0])


class _Home:
    def trajectory(self, z_o, z_a, p0, theta0):
        return np.broadcast_to(theta0, (len(np.atleast_1d(z_a)), 5, 7)).astype(np.float32)


def test_episode_records_one_ctrl_per_executed_step(debug_cfg):
    scene = build_scene("cube")
    E = np.zeros((1, 2, 5, 3), np.float32)
    E[0, 0, :, 1] = np.linspace(0.02, 0.10, 5)
    lib = EffectLibrary(E, np.full((1, 2), 10), threshold=1)
    cfg = dataclasses.replace(debug_cfg, sim=dataclasses.replace(debug_cfg.sim, epilogue_points=3))
    start = scene.home_qpos([0.6, 0.0])[None]
    goal = np.array([[0.6, 0.20, scene.rest_z]])
    (ep,) = execute(cfg, scene, _Still(scene), _Home(), lib, 0, start, goal)
    assert len(ep.executed) >= 1
    assert len(ep.ctrls) == len(ep.start_qpos) == len(ep.executed)
    assert all(c.shape == (5 + 3, 7) for c in ep.ctrls)
    np.testing.assert_array_equal(ep.start_qpos[0], start[0])
