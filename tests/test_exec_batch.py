"""Stage batching (every object, task and target height stepping together) gives the per-scene
batching's results test by test; `symjax bench eval` times both."""

import dataclasses
import json
import subprocess

import numpy as np
import pytest


@pytest.fixture(scope="module")
def small_agent(debug_cfg, tmp_path_factory):
    """A random-weight agent (tests/agent_folder.py) and a debug config with 3 tests per task
    (several target heights in Task 2) on two objects, 2 steps at most."""
    from agent_folder import random_agent

    from symjax.act.agent import load_agent

    plan = dataclasses.replace(
        debug_cfg.plan, tests_per_object=3, task_objects=("cube", "block_x"), d_max=2
    )
    cfg = dataclasses.replace(debug_cfg, plan=plan)
    path = random_agent(cfg, tmp_path_factory.mktemp("agent") / "agent")
    return cfg, path, load_agent(path)


def test_stage_batching_equals_scene_batching_test_by_test(small_agent):
    """Same plans, steps and final positions bit for bit: C MuJoCo runs every row alone, the CNMP's
    rows do not depend on the batch, and the partial executions are computed in batches whose
    rows come out as in each scene's own batch (execute.PARTIAL_CHUNK)."""
    from symjax.act.run_tasks import run_stage

    cfg, _, agent = small_agent
    agents = [(o, z, agent.library, agent.controller) for o, z in (("cube", 0), ("block_x", 1))]
    old = run_stage(cfg, agents, "cpu", batching="scene")
    new = run_stage(cfg, agents, "cpu", batching="stage")
    heights = {float(ep.goal[2]) for ep in old[0]["episodes"][2]}
    assert len(heights) > 1  # Task 2's tests span several scenes
    steps = 0
    for a, b in zip(old, new, strict=True):
        np.testing.assert_array_equal(a["task1_errors_cm"], b["task1_errors_cm"])
        np.testing.assert_array_equal(a["task2_success"], b["task2_success"])
        assert a["replans"] == b["replans"]
        for task in (1, 2):
            for x, y in zip(a["episodes"][task], b["episodes"][task], strict=True):
                assert x.executed == y.executed
                np.testing.assert_array_equal(np.stack(x.positions), np.stack(y.positions))
                if x.ctrls:  # the vmapped IK rounds by batch size on some CPUs (float32 ulps);
                    # 1 µrad / 1 µm is far below anything the physics resolves (the positions
                    # and scores above are equal exactly)
                    np.testing.assert_allclose(
                        np.stack(x.ctrls), np.stack(y.ctrls), rtol=0, atol=1e-6
                    )
                steps += len(x.executed)
    assert steps > 0  # something was executed


def test_partial_chunks_give_every_row_its_own_batchs_value(debug_cfg):
    """The partial execution of a row, computed in a padded chunk of PARTIAL_CHUNK rows, equals
    the one computed in a batch of its own size (as each scene's batch did)."""
    from symjax.act.execute import PARTIAL_CHUNK, _partial
    from symjax.sim.scene import HOME_CTRL

    rng = np.random.default_rng(0)
    T = debug_cfg.sim.T
    traj = (HOME_CTRL + rng.normal(0, 0.2, (11, T, 7))).astype(np.float32)
    t = rng.integers(1, T + 1, 11)
    n_epi = debug_cfg.sim.epilogue_points
    chunked = _partial(n_epi, traj, t, PARTIAL_CHUNK)
    for lo, hi in ((0, 3), (3, 8), (8, 11)):
        np.testing.assert_array_equal(chunked[lo:hi], _partial(n_epi, traj[lo:hi], t[lo:hi], None))


@pytest.mark.slow
def test_cli_bench_eval(small_agent, tmp_path):
    """`symjax bench eval` through the console script: both modes, identical results, eval.json."""
    _, path, _ = small_agent
    out = tmp_path / "bench"
    cmd = ["symjax", "bench", "eval", "--agent", str(path), "--tests", "2", "--out", str(out),
           "--backend", "cpu", "--quiet"]  # fmt: skip
    r = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr[-2000:]
    res = json.loads((out / "eval.json").read_text())
    assert res["identical"] and res["tests_compared"] > 0
    for mode in ("scene", "stage"):
        assert all(p["episodes_per_s"] > 0 for p in res[mode]["passes"])
        for p in res[mode]["passes"]:  # the physics is timed inside the pass and counted
            assert 0 < p["physics_s"] < p["s"] and p["physics_steps"] > 0
    assert "physics alone" in res["markdown"]


def test_an_engine_whose_tests_have_all_ended_runs_no_physics():
    """When every test on one engine has ended while another engine's go on, that engine is not
    called (an empty batch is not a physics run)."""
    from types import SimpleNamespace

    from symjax.act.execute import _step_physics

    class Refuses:
        def run(self, *args, **kwargs):
            raise AssertionError("an engine with no active test was run")

    scene = SimpleNamespace(home_qpos=lambda: np.zeros(15), obj_qpos=8, target_qpos=None)
    jobs = [SimpleNamespace(scene=scene, engine=Refuses(), which=0)]
    qpos = [np.zeros((3, 15))]
    ctrl_of_another_engine = {(1, 0): np.zeros((65, 7), np.float32)}
    _step_physics(jobs, [0], [[None] * 3], qpos, {}, ctrl_of_another_engine, idle=False)


# slow (~40 s: the three evaluation stages of the debug run)
@pytest.mark.slow
def test_cli_bench_stages(debug_run, tmp_path):
    """`symjax bench stages` through the console script: the debug agent under the debug counts
    runs every evaluation stage; the episodes are the stages' own test records."""
    cfg, root, _, _ = debug_run
    out = tmp_path / "bench"
    cmd = ["symjax", "bench", "stages", "--agent", str(root / "t2" / "agent"), "--data",
           str(root / "ds"), "--counts", "debug", "--out", str(out), "--quiet"]  # fmt: skip
    r = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr[-2000:]
    res = json.loads((out / "stages_debug.json").read_text())
    p = cfg.plan
    tests = 2 * p.tests_per_object * p.runs  # both tasks
    st = res["stages"]
    assert st["tasks"]["episodes"] == {"ours": tests * len(p.task_objects)}
    novel = tests * len(p.novel_objects)
    assert st["fewshot"]["episodes"] == {"ours": novel, "visual": novel}
    assert st["oracle"]["episodes"]["ik"] == tests * len(p.task_objects)
    assert all(s["s"] > 0 and s["physics_steps"] > 0 for s in st.values())
    assert res["total_s"] == pytest.approx(sum(s["s"] for s in st.values()))
    kept = out / "stages_debug"  # the stages' own outputs, beside the timing
    for name in ("results.json", "oracle_results.json", "fewshot_results.json"):
        assert (kept / name).is_file()


def test_cli_bench_stages_refuses_without_the_agents_data(tmp_path):
    cmd = ["symjax", "bench", "stages", "--out", str(tmp_path), "--quiet"]
    r = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert r.returncode != 0
    assert r.stderr.strip().splitlines() == [
        "symjax bench: error: bench stages needs --data: the dataset the agent was trained on"
    ]


def test_bench_stages_refuses_a_dataset_of_other_settings(debug_cfg):
    from symjax.bench.stages import BenchError, _same_data

    d = debug_cfg.to_dict()
    _same_data(debug_cfg, {"config": {"sim": d["sim"], "collect": d["collect"]}}, "ds")
    other = dict(d["sim"], timestep=0.001)
    with pytest.raises(BenchError, match="other sim settings"):
        _same_data(debug_cfg, {"config": {"sim": other, "collect": d["collect"]}}, "ds")


def test_the_risk_weight_reaches_every_tests_planner_as_its_librarys_penalty(
    small_agent, monkeypatch
):
    from symjax.act import run_tasks
    from symjax.library import EffectLibrary

    cfg, _, agent = small_agent
    n_o, n_a = agent.library.support.shape
    spread = np.linspace(0.01, 0.1, n_o * n_a).reshape(n_o, n_a).astype(np.float32)
    library = dataclasses.replace(agent.library, spread=spread)
    seen = []

    class Caught(Exception):
        pass

    def catch(cfg, jobs, *args, **kwargs):
        seen.extend(jobs)
        raise Caught

    monkeypatch.setattr(run_tasks, "execute_jobs", catch)
    for weight in (0.0, 2.0):
        seen.clear()
        plan = dataclasses.replace(cfg.plan, risk_weight=weight)
        spec = run_tasks.Spec(2, "cube", 1, library, agent.controller, 3, seed=0)
        with pytest.raises(Caught):
            run_tasks.run_specs(dataclasses.replace(cfg, plan=plan), [spec], "cpu")
        want = () if weight == 0 else tuple(float(2.0 * s) for s in spread[1])
        assert seen and all(p.action_penalty == want for job in seen for p in job.params)
        assert all(p.obstacles for job in seen for p in job.params)  # Task 2's settings kept
        # a Task 2 test stops once its object rests on its target: the success rule
        for job in seen:
            on = np.column_stack([[p.obstacles[0][0] + p.obstacles[0][3] for p in job.params],
                                  [p.obstacles[0][1] + p.obstacles[0][4] for p in job.params],
                                  job.goals[:, 2] - 0.055]) / [2, 2, 1]  # fmt: skip
            assert job.stop(on).all() and not job.stop(on + [0.1, 0.0, 0.0]).any()
    unknown = EffectLibrary(library.E, library.support, library.threshold)  # no spread
    assert unknown.penalty(1, 2.0) == ()
