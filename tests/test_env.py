"""The Gymnasium environment: the API checker, and recorded executions of our executor and of the
Diffusion Policy's replayed through it end where the stages' code put them, with their scores."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import symjax.envs  # noqa: F401  (registers the environments)
from symjax.envs.task_env import HOME, RELEASE, TaskEnv
from symjax.sim.scene import HOME_CTRL

N_TESTS = 2  # the debug preset's tests per object


class PushController:
    """Stands in for a CNMP with the same interface: action symbol a is a push towards direction
    a * 2 pi / A from where the object is (symjax.act.oracle.IkController), its first command the
    home pose exactly (as every recorded primitive starts)."""

    def __init__(self, cfg, scene, n_dir: int):
        from symjax.act.oracle import ActionTable, IkController
        from symjax.sim.primitives import PUSH

        dirs = np.arange(n_dir) * 2 * np.pi / n_dir
        table = ActionTable(np.full(n_dir, PUSH), dirs, np.zeros(n_dir), np.ones(n_dir, int))
        self.ik = IkController(table, scene.half_extent, cfg.sim)

    def trajectory(self, z_o, z_a, p0, theta0_raw=None):
        ctrl = self.ik.trajectory(z_o, z_a, p0).copy()
        ctrl[:, 0] = HOME_CTRL
        return ctrl


def push_library(cfg, n_dir: int):
    """An effect library of object symbol 0: push a moves the object 20 cm along its direction."""
    from symjax.library import EffectLibrary

    T = cfg.sim.T
    dirs = np.arange(n_dir) * 2 * np.pi / n_dir
    frac = np.linspace(0, 1, T)[None, :, None]
    unit = np.stack([np.cos(dirs), np.sin(dirs), np.zeros(n_dir)], 1)[:, None, :]
    E = (cfg.sim.distance * frac * unit)[None].astype(np.float32)
    return EffectLibrary(E, np.full((1, n_dir), 10), threshold=1)


@pytest.fixture(scope="module")
def cfg(debug_cfg):
    return dataclasses.replace(debug_cfg, plan=dataclasses.replace(debug_cfg.plan, d_max=3))


def test_check_env_and_the_episode_rules(cfg):
    from gymnasium.utils.env_checker import check_env

    env = gym.make("symjax/Task2-v0", cfg=cfg, obj="cube", chunk=cfg.sim.T)
    check_env(env.unwrapped, skip_render_check=True)
    from symjax.act.tasks import task2_tests
    from symjax.sim.scene import build_scene

    tests = task2_tests(cfg, N_TESTS, 1, build_scene("cube").rest_z)
    obs, info = env.reset(seed=1, options={"test": 1})
    np.testing.assert_allclose(obs["object_pos"][:2], tests.start[1])
    np.testing.assert_allclose(obs["goal"], tests.goal[1])
    np.testing.assert_allclose(obs["target"], [*tests.target_xy[1], tests.target_height[1]])
    assert (info["test"], info["seed"], info["stacked"]) == (1, 1, False)
    T = cfg.sim.T
    hold = {"ctrl": np.tile(HOME_CTRL, (T, 1)), "end": 0}
    steps = 0
    terminated = False
    while not terminated:  # one chunk of T covers a primitive: each execution is then released
        obs, reward, terminated, truncated, info = env.step(hold)
        steps += 1
        assert not truncated and abs(reward) < 1e-4  # the arm at home never touches the cube
    assert steps == cfg.plan.d_max and info["executions"] == cfg.plan.d_max
    assert obs["executions_left"] == 0 and info["trace"].shape == (T, 3)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(hold)
    _, info = env.reset()  # no seed: the next test of the same set
    assert (info["test"], info["seed"]) == (0, 1)
    with pytest.raises(ValueError, match="action end"):
        env.step(hold | {"end": 3})
    with pytest.raises(ValueError, match="test 5"):
        env.reset(options={"test": 5})
    env.close()


@pytest.mark.parametrize("task", [1, 2])
def test_our_executor_replayed_through_the_env_ends_where_the_stage_put_the_object(cfg, task):
    """run_task (the planning stages' code: tests, planner, executor, scoring) with a push
    controller; every executed step's commands, sent as one chunk ending at home, reach the
    same positions and the same score: same C MuJoCo, same inputs."""
    from symjax.act.run_tasks import run_task
    from symjax.sim.scene import build_scene

    n_dir, seed = 8, 0
    ctl = PushController(cfg, build_scene("cube"), n_dir)
    res = run_task(cfg, task, "cube", 0, push_library(cfg, n_dir), ctl, N_TESTS, seed, "cpu")
    T = cfg.sim.T + cfg.sim.epilogue_points
    env = TaskEnv(task, "cube", cfg=cfg, chunk=T, n_tests=N_TESTS)
    moved = 0.0
    for i, ep in enumerate(res["episodes"]):
        obs, info = env.reset(seed=seed, options={"test": i})
        np.testing.assert_array_equal(obs["object_pos"], ep.positions[0])
        for k, ctrl in enumerate(ep.ctrls):
            obs, _, terminated, _, info = env.step({"ctrl": ctrl, "end": HOME})
            np.testing.assert_allclose(obs["object_pos"], ep.positions[k + 1], atol=1e-12)
        moved = max(moved, float(np.linalg.norm(ep.final[:2] - ep.positions[0][:2])))
        if task == 1:
            assert info["error_cm"] == pytest.approx(res["errors_cm"][i], abs=1e-9)
        else:
            assert info["stacked"] == res["success"][i]
    assert moved > 0.05  # the pushes moved the object: the replay is not of a resting scene
    env.close()


class PushPolicy:
    """Stands in for the Diffusion Policy with its sampling interface: at the first chunk of an
    execution, a push from the observed object position towards the execution's goal
    (symjax.act.oracle's IK primitive); chunk c returns its rows c * n_act ... + H - 1."""

    def __init__(self, cfg):
        from symjax.act.oracle import _trajectories

        self.cfg, self.make, self.calls, self.ref = cfg, _trajectories(cfg.sim), 0, None

    def sample(self, depth, pos, cmd, goal, key, ctrl_range=None):
        import jax.numpy as jnp

        from symjax.sim.primitives import PUSH
        from symjax.sim.scene import build_scene

        c, n_act, H = self.cfg.dp, self.cfg.dp.n_action_steps, self.cfg.dp.horizon
        chunks = -(-self.cfg.sim.T // n_act)
        k = self.calls % chunks
        if k == 0:
            p = pos[:, -1]
            d = np.arctan2(goal[:, 1] - p[:, 1], goal[:, 0] - p[:, 0]).astype(np.float32)
            B = len(p)
            half = jnp.tile(jnp.asarray(build_scene("cube").half_extent, jnp.float32), (B, 1))
            self.ref = np.asarray(
                self.make(jnp.asarray(p), half, jnp.full(B, PUSH), jnp.asarray(d), jnp.zeros(B))
            )
        self.calls += 1
        T, o = self.ref.shape[1], c.n_obs_steps - 1  # rows o .. o + n_act - 1 are executed
        rows = np.minimum(k * n_act + np.arange(H - o), T - 1)
        out = np.zeros((len(pos), H, 7), np.float32)
        out[:, o:] = self.ref[:, rows]
        out[:, :o] = self.ref[:, rows[:1]]
        return out


@pytest.mark.parametrize("task", [1, 2])
def test_diffusion_policy_executions_replayed_through_the_env_score_the_same(cfg, task):
    """run_dp_task (the baseline stage's code) with a scripted policy; its commands sent chunk by
    chunk through the env, each execution released there, end at the same positions and score.
    The epilogue is computed again from one row instead of the batch: float32 rounding, well
    under a micrometre."""
    from symjax.baselines.dp_tasks import n_chunks, run_dp_task

    seed = 1
    res = run_dp_task(cfg, task, "cube", PushPolicy(cfg), N_TESTS, seed, "cpu")
    n_act = cfg.dp.n_action_steps
    chunks = n_chunks(cfg.sim.T, n_act)
    env = TaskEnv(
        task, "cube", cfg=cfg, chunk=n_act, n_tests=N_TESTS, max_executions=cfg.dp.max_executions
    )
    moved = 0.0
    for i, ep in enumerate(res["episodes"]):
        obs, info = env.reset(seed=seed, options={"test": i})
        for k, ctrl in enumerate(ep.ctrls):
            for c in range(chunks):
                end = RELEASE if c == chunks - 1 else 0
                chunk = ctrl[c * n_act : (c + 1) * n_act]
                obs, _, _, _, info = env.step({"ctrl": chunk, "end": end})
            np.testing.assert_allclose(obs["object_pos"], ep.positions[k + 1], atol=1e-6)
        moved = max(moved, float(np.linalg.norm(ep.final[:2] - ep.positions[0][:2])))
        if task == 1:
            assert info["error_cm"] == pytest.approx(res["errors_cm"][i], abs=1e-4)
        else:
            assert info["stacked"] == res["success"][i]
    assert moved > 0.05
    env.close()
