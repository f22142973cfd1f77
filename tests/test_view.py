"""`symjax view`: headless it says so in one line, names `symjax render` and exits 2 before
loading anything; it takes plan's flags; the replayed trajectory is each step's run again.
`symjax plan`, whose test view replays, prints every plan and step and the do-nothing score."""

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


def test_cli_plan_prints_every_step_and_the_do_nothing_score(tmp_path, debug_cfg, capsys):
    import dataclasses
    import re

    from agent_folder import random_agent

    from symjax.cli import main

    cfg = dataclasses.replace(
        debug_cfg, collect=dataclasses.replace(debug_cfg.collect, backend="cpu")
    )
    path = random_agent(cfg, tmp_path / "agent")
    argv = ["plan", "--preset", "debug", "--backend", "cpu", "--quiet", "--agent", str(path)]
    assert main(argv + ["--out", str(tmp_path / "out")]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    start, goal = (
        np.array(re.search(rf"{k} \[([^\]]*)\]", lines[0]).group(1).split(), float)
        for k in ("start", "goal")
    )
    assert lines[1].startswith("plan: ")
    steps = [ln for ln in lines if ln.startswith("  step ")]
    n, replans = map(int, re.match(r"(\d+) steps, (\d+) replans;", lines[-1]).groups())
    assert len(steps) == n >= 1 and sum(ln.startswith("replan after") for ln in lines) == replans
    for k, ln in enumerate(steps, 1):
        assert re.match(rf"  step {k}: z_o=\d+ z_a=\d+( \(\w+\))? t=\d+/{cfg.sim.T} ", ln), ln
    idle = float(re.search(r"doing nothing: ([\d.]+) cm", lines[-1]).group(1))
    # start and goal printed to 1 mm: each coordinate of their difference is off by <= 0.1 cm
    assert abs(idle - 100 * np.linalg.norm(goal - start)) <= 0.1 * np.sqrt(3) + 0.005
