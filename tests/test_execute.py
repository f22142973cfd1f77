"""Execution: a debug-preset Task 1 episode end to end on the cpu backend; drift forces replans."""

import dataclasses

import numpy as np
import pytest

from symjax.act.execute import execute, needs_replan, safe_plan
from symjax.library import EffectLibrary
from symjax.sim.backends import Rollout
from symjax.sim.scene import build_scene


def test_needs_replan_threshold():
    assert needs_replan([0.0, 0, 0], [0.031, 0, 0], 0.03)
    assert not needs_replan([0.0, 0, 0], [0.029, 0, 0], 0.03)


class PushAlongX:
    """A stand-in engine: every executed step moves the object +10 cm in x, whatever was planned."""

    def __init__(self, scene):
        self.scene = scene

    def run(self, qpos, ctrl):
        q = self.scene.obj_qpos
        out = np.array(qpos)
        out[:, q] += 0.10
        return Rollout(np.zeros((len(qpos), ctrl.shape[1], 1)), out, np.zeros((len(qpos), 3)))


class HomeController:
    def trajectory(self, z_o, z_a, p0, theta0):
        return np.broadcast_to(theta0, (len(np.atleast_1d(z_a)), 5, 7)).astype(np.float32)


def test_safe_plan_turns_a_refused_start_into_an_empty_plan_but_not_a_bad_engine(debug_cfg):
    from symjax.planning import PlanParams

    lib = np.zeros((1, 2, 3))
    lib[0, :, 0] = [0.05, 0.1]
    off_table = np.array([0.1, 0.0, 0.02])  # outside the planning bounds
    params = PlanParams.from_config(debug_cfg.plan)
    times = []
    res = safe_plan(lib, np.ones(1, bool), off_table, off_table + 0.1, params, times)
    assert not res.reached and res.message.startswith("not planned:") and len(times) == 1
    with pytest.raises(ValueError, match="unknown planner engine"):
        safe_plan(lib, np.ones(1, bool), off_table, off_table + 0.1, params, engine="gpu")


def test_drift_above_delta_triggers_a_replan(debug_cfg):
    scene = build_scene("cube")
    E = np.zeros((1, 2, 5, 3), np.float32)
    E[0, 0, :, 1] = np.linspace(0.02, 0.10, 5)  # action 0 moves +y, action 1 moves -y
    E[0, 1, :, 1] = -np.linspace(0.02, 0.10, 5)
    lib = EffectLibrary(E, np.full((1, 2), 10), threshold=1)
    cfg = dataclasses.replace(debug_cfg, sim=dataclasses.replace(debug_cfg.sim, epilogue_points=3))
    start = scene.home_qpos([0.6, 0.0])[None]
    goal = np.array([[0.6, 0.30, scene.rest_z]])
    (ep,) = execute(cfg, scene, PushAlongX(scene), HomeController(), lib, 0, start, goal)
    assert ep.replans >= 1  # the object went +x, the library said +y
    assert len(ep.executed) <= cfg.plan.d_max
    np.testing.assert_allclose(ep.positions[1][0] - ep.positions[0][0], 0.10)


def test_a_test_at_its_tasks_end_state_executes_nothing_more(debug_cfg):
    from symjax.act.execute import Job, execute_jobs
    from symjax.act.records import episode_records

    scene = build_scene("cube")
    E = np.zeros((1, 1, 5, 3), np.float32)
    E[0, 0, :, 0] = np.linspace(0.02, 0.10, 5)  # +10 cm in x, as the stand-in engine moves it
    lib = EffectLibrary(E, np.full((1, 1), 10), threshold=1)
    cfg = dataclasses.replace(debug_cfg, sim=dataclasses.replace(debug_cfg.sim, epilogue_points=3))
    start = np.stack([scene.home_qpos([0.5, 0.0]), scene.home_qpos([0.5, 0.1])])
    goals = np.array([[0.7, 0.0, scene.rest_z], [0.7, 0.1, scene.rest_z]])

    def run(stop):
        job = Job(scene, PushAlongX(scene), HomeController(), lib, 0, start, goals, stop=stop)
        return execute_jobs(cfg, [job])[0]

    free = run(None)
    assert [len(ep.executed) for ep in free] == [2, 2] and all(ep.stopped is None for ep in free)
    # the first test counts as done once its object has passed x = 0.55 m
    done = run(lambda pos: (pos[:, 0] > 0.55) & (pos[:, 1] < 0.05))
    assert [len(ep.executed) for ep in done] == [1, 2] and [ep.stopped for ep in done] == [1, None]
    assert done[0].replans == 0 and len(done[0].plan.steps) == 2  # its plan is kept as made
    res = {"tests": None, "task": 1, "object": "cube", "episodes": done,
           "errors_cm": np.zeros(2)}  # fmt: skip
    from symjax.act.tasks import Tests

    res["tests"] = Tests(1, start[:, :2], goals, np.zeros((2, 2)), np.zeros(2))
    recs = episode_records(res, 0)
    assert recs[0]["stopped_after_step"] == 1 and "stopped_after_step" not in recs[1]


def test_task1_episode_end_to_end_cpu(debug_run):
    from symjax.act.run_tasks import object_symbol, run_task

    cfg, _, _, agent = debug_run  # the shared debug dataset and agent (tests/conftest.py)
    tr = agent.trained
    z_o = object_symbol(tr, "cube", cfg)
    res = run_task(cfg, 1, "cube", z_o, agent.library, agent.controller, n=2, seed=0, backend="cpu")
    assert res["errors_cm"].shape == (2,) and np.isfinite(res["errors_cm"]).all()
    for ep in res["episodes"]:
        assert len(ep.positions) == len(ep.executed) + 1 <= cfg.plan.d_max + 1
        assert np.isfinite(np.stack(ep.positions)).all()
    res2 = run_task(
        cfg, 2, "cube", z_o, agent.library, agent.controller, n=2, seed=0, backend="cpu"
    )
    assert res2["success"].dtype == bool and res2["success"].shape == (2,)


def test_episode_records_every_plan_and_says_when_each_test_ends(debug_cfg):
    from symjax.act.execute import episode_lines

    scene = build_scene("cube")
    E = np.zeros((1, 2, 5, 3), np.float32)
    E[0, 0, :, 1] = np.linspace(0.02, 0.10, 5)  # +y; the stand-in engine moves +x instead
    lib = EffectLibrary(E, np.full((1, 2), 10), threshold=1)
    cfg = dataclasses.replace(debug_cfg, sim=dataclasses.replace(debug_cfg.sim, epilogue_points=3))
    start = np.stack([scene.home_qpos([0.6, 0.0]), scene.home_qpos([0.1, 0.0])])  # 2nd: off bounds
    goals = np.array([[0.6, 0.30, scene.rest_z], [0.6, 0.0, scene.rest_z]])
    told = []
    args = (cfg, scene, PushAlongX(scene), HomeController(), lib, 0, start, goals)
    eps = execute(*args, on_finished=told.append)
    assert sum(told) == 2 and told[0] == 1  # the unplanned test ends before any step
    ep, idle = eps
    assert len(ep.plans) == ep.replans + 1 >= 2 and ep.plans[0][:2] == (0, None)
    for k, drift, res in ep.plans[1:]:
        assert 0 < k < cfg.plan.d_max and drift > cfg.plan.drift_delta
        # the drift is from where the library said the object would be to where it is, and the
        # replan starts there
        np.testing.assert_allclose(drift, np.linalg.norm(ep.positions[k] - ep.predicted[k]))
        np.testing.assert_allclose(res.positions[0], ep.positions[k])
    assert ep.plans[-1][2] is ep.plan and ep.z_o == 0
    lines = episode_lines(ep, cfg.sim.T, {0: "push"})
    assert lines[0].startswith("plan:")
    assert sum(ln.startswith("replan after step") for ln in lines) == ep.replans
    steps = [ln for ln in lines if ln.startswith("  step")]
    assert len(steps) == len(ep.executed) and all("z_a=0 (push)" in ln for ln in steps)
    assert idle.executed == [] and episode_lines(idle, cfg.sim.T)[-1] == "  nothing executed"
    again = execute(*args)  # the records change no result
    for a, b in zip(eps, again, strict=True):
        np.testing.assert_array_equal(np.stack(a.positions), np.stack(b.positions))
        assert a.executed == b.executed


def test_tests_progress_counts_every_test_once(debug_cfg):
    """Runners that report finished tests themselves and runners that do not both end with the
    bar at the number of tests; a nested block shares the outer bar."""
    import types

    from symjax.act.run_tasks import _advance, run_episodes, tests_progress

    def run_batch(scene, engine, qpos, tests, rows, j):
        _advance(1)  # this runner reports its first test, run_episodes counts the rest
        return [types.SimpleNamespace(final=tests.goal[i]) for i in rows]

    n = 5
    with tests_progress(True, 2 * n, "tests") as bar:
        with tests_progress(True, n, "inner") as inner:
            assert inner is bar
            run_episodes(debug_cfg, 2, "cube", n, 0, "cpu", run_batch)  # a batch per height
        run_episodes(debug_cfg, 1, "cube", n, 0, "cpu", run_batch)
        assert bar.n == 2 * n
    with tests_progress(False, n, "off") as off:
        assert off is None
        run_episodes(debug_cfg, 1, "cube", n, 0, "cpu", run_batch)  # _advance without a bar


def test_outcome_lines(debug_cfg):
    import types

    from symjax.act.run_tasks import outcome

    goal = np.array([0.7, 0.0, 0.025])
    ep = types.SimpleNamespace(positions=[goal + [0, 0.1, 0], goal + [0, 0.015, 0]], goal=goal)
    ep.final = ep.positions[-1]
    res = {"task": 1, "episodes": [ep], "errors_cm": np.array([1.5])}
    ok, line = outcome(debug_cfg, res, 0)  # within plan.epsilon = 2 cm; the start was 10 cm off
    assert ok and line.startswith("reached: error 1.50 cm") and "doing nothing: 10.00 cm" in line
    res["errors_cm"] = np.array([2.5])
    assert not outcome(debug_cfg, res, 0)[0]
    assert len(outcome(debug_cfg, res, 0, short=True)[1]) <= 45
    res = {"task": 2, "episodes": [ep], "success": np.array([False])}
    ok, line = outcome(debug_cfg, res, 0)
    assert not ok and line.startswith("not stacked (ends 1.50 cm")
