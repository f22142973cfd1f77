"""Task 1 (reposition) and Task 2 (stack) as a Gymnasium environment over the stages' seeded tests.

An episode is one test of the preset's seeded set (symjax.act.tasks; the set of seed s is the one
`symjax.act.run_tasks.run_task(..., seed=s)` runs, Task 2 on one scene per target height) and at
most `max_executions` executions (the planner's d_max, the Diffusion Policy's 4). An execution
starts with the arm at home at rest, the object and the target block where the last one left
them; each step sends one chunk of joint targets (symjax.envs.stepping: the physics state carries
over from chunk to chunk) and says whether the execution goes on, ends with the epilogue the
planner's partial executions get (open, lift, settle), or ends at once (the chunk carried its own
release). An execution that has sent ceil(T / chunk) chunks ends with the epilogue. The episode
terminates when its last execution ends; its score in `info` follows run_episodes' rules (Task 1:
100 * |object - goal| in cm; Task 2: symjax.act.tasks.stacked).

    env = gymnasium.make("symjax/Task2-v0", preset="quick", obj="cube")
    obs, info = env.reset(seed=0, options={"test": 3})
"""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from symjax.act.tasks import Tests, make_tests, stacked
from symjax.config import Config, get_config
from symjax.envs.stepping import at_home, release, run_chunk
from symjax.sim.backends import make_engine
from symjax.sim.depth import depth_images
from symjax.sim.scene import build_scene

CONTINUE, RELEASE, HOME = 0, 1, 2  # the values of the action's "end"


def _row(tests: Tests, k: int) -> Tests:
    """Test k of a set, as a set of one."""
    pick = lambda a: a[k : k + 1]  # noqa: E731
    return Tests(tests.task, *(pick(getattr(tests, f.name)) for f in dataclasses.fields(Tests)[1:]))


def score(tests: Tests, final: np.ndarray, rest_z: float) -> dict:
    """run_episodes' rules on final object positions [B, 3]: {"error_cm": [B]} for Task 1,
    {"stacked": [B] bool} for Task 2."""
    if tests.task == 1:
        return {"error_cm": 100 * np.linalg.norm(final - tests.goal, axis=1)}
    return {"stacked": stacked(final, tests, rest_z)}


class TaskEnv(gym.Env):
    """One object, one task, the seeded tests of a config (`cfg`, or the preset named).

    Action (Dict): "ctrl" [chunk, 7] float32 joint targets for the next `chunk` control points
    (6 arm joints in rad, the gripper's finger in m; clipped to the actuators' range), the points
    the CNMP controller and the Diffusion Policy send to the engine; "end" 0 CONTINUE, 1 RELEASE
    (the epilogue, then home), 2 HOME (home at once).
    Observation (Dict, float64): object_pos [3], object_quat [4], arm_qpos [8] and arm_qvel [8]
    (6 arm joints, 2 fingers), tcp_pos [3], last_ctrl [7], goal [3], target [3] (the target
    block's centre xy and height; zeros in Task 1), executions_left, points_sent (in this
    execution); with depth=True also depth [64, 64] float32, the object-centred image.
    Reward: the object's progress (m) towards the goal (Task 2: towards resting on the target).
    Info: test, seed, object_pos, executions, trace [chunk, 3] (the object's position sensor at
    the chunk's control points, float32), error_cm (Task 1) or stacked (Task 2)."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        task: int = 1,
        obj: str = "cube",
        preset: str = "quick",
        cfg: Config | None = None,
        chunk: int | None = None,
        max_executions: int | None = None,
        n_tests: int | None = None,
        backend: str = "cpu",
        depth: bool = False,
    ):
        if task not in (1, 2):
            raise ValueError(f"task must be 1 or 2, got {task!r}")
        self.cfg = cfg if cfg is not None else get_config(preset)
        self.task, self.obj, self.backend, self.depth = task, obj, backend, depth
        self.chunk = chunk or self.cfg.dp.n_action_steps
        self.max_executions = max_executions or self.cfg.plan.d_max
        self.n_tests = n_tests or self.cfg.plan.tests_per_object
        self.max_points = -(-self.cfg.sim.T // self.chunk) * self.chunk
        self.rest_z = build_scene(obj).rest_z  # as run_episodes: the scene without the target
        lo, hi = (build_scene(obj).m.actuator_ctrlrange[:7].T).astype(np.float32)
        self._lo, self._hi = lo, hi
        self.action_space = spaces.Dict(
            {
                "ctrl": spaces.Box(
                    np.tile(lo, (self.chunk, 1)), np.tile(hi, (self.chunk, 1)), dtype=np.float32
                ),
                "end": spaces.Discrete(3),
            }
        )
        vec = lambda n: spaces.Box(-np.inf, np.inf, (n,), np.float64)  # noqa: E731
        obs = {
            "object_pos": vec(3),
            "object_quat": vec(4),
            "arm_qpos": vec(8),
            "arm_qvel": vec(8),
            "tcp_pos": vec(3),
            "last_ctrl": vec(7),
            "goal": vec(3),
            "target": vec(3),
            "executions_left": spaces.Discrete(self.max_executions + 1),
            "points_sent": spaces.Discrete(self.max_points + 1),
        }
        if depth:
            s = self.cfg.sim.depth_size
            obs["depth"] = spaces.Box(0.0, np.inf, (s, s), np.float32)
        self.observation_space = spaces.Dict(obs)
        self._tests: dict[int, Tests] = {}
        self._engines: dict = {}
        self._seed, self._test = 0, -1
        self._carry = None

    # -- the tests and the engines, made once per seed / scene

    def tests(self, seed: int) -> Tests:
        """The seeded test set `seed` of this config ([n_tests] tests)."""
        if seed not in self._tests:
            self._tests[seed] = make_tests(
                self.cfg, self.task, self.n_tests, seed, build_scene(self.obj)
            )
        return self._tests[seed]

    def _engine(self, height):
        if height not in self._engines:
            scene = build_scene(self.obj, height)
            self._engines[height] = (scene, make_engine(scene, self.cfg.sim.n_sub, self.backend))
        return self._engines[height]

    # -- gymnasium

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """seed: the test set (run r of the stages uses seed r), test 0 of it unless
        options["test"] names another; no seed: the next test of the current set."""
        super().reset(seed=seed)
        options = options or {}
        if seed is not None:
            self._seed, self._test = int(seed), -1
        k = int(options.get("test", (self._test + 1) % self.n_tests))
        if not 0 <= k < self.n_tests:
            raise ValueError(
                f"test {k} is not one of the set's {self.n_tests} (0..{self.n_tests - 1})"
            )
        self._test = k
        self.test = _row(self.tests(self._seed), k)
        h = None if self.task == 1 else float(self.test.target_height[0])
        self.scene, self.engine = self._engine(h)
        txy = None if h is None else self.test.target_xy[0]
        qpos = self.scene.home_qpos(self.test.start[0], txy)[None]
        self._carry = at_home(self.scene, qpos)
        self._executions, self._trace = 0, np.zeros((0, 3), np.float32)
        self._dist = self._distance()
        return self._obs(), self._info()

    def step(self, action):
        if self._carry is None or self._executions >= self.max_executions:
            raise RuntimeError("the episode is over: call reset()")
        ctrl = np.clip(np.asarray(action["ctrl"], np.float32), self._lo, self._hi)
        if ctrl.shape != (self.chunk, 7):
            raise ValueError(f"action ctrl must be [{self.chunk}, 7], got {list(ctrl.shape)}")
        end = int(action["end"])
        if end not in (CONTINUE, RELEASE, HOME):
            raise ValueError(f"action end must be 0 (continue), 1 (release) or 2 (home), got {end}")
        self._carry, roll = run_chunk(self.engine, self._carry, ctrl[None])
        self._trace = self.scene.sensor(roll.sensordata[0], "object_pos").astype(np.float32)
        if end == CONTINUE and self._carry.points >= self.max_points:
            end = RELEASE
        if end == RELEASE:
            self._carry, _ = release(self.engine, self._carry, self.cfg.sim.epilogue_points)
        if end != CONTINUE:
            self._carry = at_home(self.scene, self._carry.qpos)
            self._executions += 1
        dist = self._distance()
        reward, self._dist = self._dist - dist, dist
        terminated = self._executions >= self.max_executions
        return self._obs(), float(reward), terminated, False, self._info()

    def close(self):
        for _, engine in self._engines.values():
            engine.close()
        self._engines = {}

    # -- what the policy and the scorer see

    def object_pos(self) -> np.ndarray:
        q = self.scene.obj_qpos
        return self._carry.qpos[0, q : q + 3].copy()

    def _distance(self) -> float:
        aim = self.test.goal[0].copy()
        if self.task == 2:
            aim[2] = self.test.target_height[0] + self.rest_z
        return float(np.linalg.norm(self.object_pos() - aim))

    def _obs(self) -> dict:
        m, c = self.scene.m, self._carry
        q = self.scene.obj_qpos
        d = mujoco.MjData(m)
        d.qpos[:] = c.qpos[0]
        mujoco.mj_kinematics(m, d)
        target = np.zeros(3)
        if self.task == 2:
            target = np.r_[self.test.target_xy[0], self.test.target_height[0]]
        qvel = np.zeros(m.nv) if c.qvel is None else c.qvel[0]
        obs = {
            "object_pos": c.qpos[0, q : q + 3].copy(),
            "object_quat": c.qpos[0, q + 3 : q + 7].copy(),
            "arm_qpos": c.qpos[0, :8].copy(),
            "arm_qvel": np.array(qvel[:8], np.float64),
            "tcp_pos": d.site("tcp").xpos.copy(),
            "last_ctrl": c.prev[0].astype(np.float64),
            "goal": self.test.goal[0].astype(np.float64),
            "target": target.astype(np.float64),
            "executions_left": self.max_executions - self._executions,
            "points_sent": c.points,
        }
        if self.depth:
            s = self.cfg.sim
            obs["depth"] = depth_images(
                self.scene, c.qpos, s.camera_height, s.depth_size, s.camera_fovy
            )[0].astype(np.float32)
        return obs

    def _info(self) -> dict:
        final = self.object_pos()[None]
        info = {
            "test": self._test,
            "seed": self._seed,
            "object_pos": final[0],
            "executions": self._executions,
            "trace": self._trace,
        }
        return info | {k: v[0].item() for k, v in score(self.test, final, self.rest_z).items()}
