"""The simulator planner (act.ceiling): its scores by hand, one batched screen per step, an easy
Task 1 test it gets closer than doing nothing, the stage's rows, and its config refusals."""

import dataclasses

import numpy as np
import pytest


def test_screen_score_is_the_distance_to_the_goal_segment():
    from symjax.act.ceiling import screen_scores

    pos = np.array([[0.3, 0.4, 0.05], [0.0, 0.0, 0.30], [0.0, 0.0, 0.01], [0.0, 0.0, 0.1]])
    got = screen_scores(pos, np.zeros(2), 0.05, 0.2)
    assert got == pytest.approx([0.5, 0.1, 0.04, 0.0])


def test_task2_score_puts_any_stack_before_any_miss(debug_cfg):
    from symjax.act.ceiling import MISSED, final_scores
    from symjax.act.tasks import task2_tests

    tests = task2_tests(debug_cfg, 1, 0, 0.025)
    top = tests.target_height[0] + 0.025
    (x, y) = tests.target_xy[0]
    final = np.array([[x + 0.03, y, top], [x + 0.06, y, 0.025]])  # on the target's edge; beside it
    s = final_scores(final, tests, 0, 0.025)
    assert s[0] == pytest.approx(0.03) and s[1] > MISSED > s[0]


def test_candidates_aim_every_primitive_at_the_goal(debug_cfg):
    from symjax.act.ceiling import candidates
    from symjax.sim.primitives import PICK_X, PICK_Y, PUSH

    cfg = dataclasses.replace(
        debug_cfg, ceiling=dataclasses.replace(debug_cfg.ceiling, aim=(0.0, 0.2), n_dir=3)
    )
    prim, direc, lift = candidates(np.zeros(3), np.array([0.0, 1.0]), cfg, np.random.default_rng(0))
    n_dir = 2 + 3
    assert len(prim) == n_dir * (1 + 2 * len(cfg.ceiling.lifts))
    assert set(prim.tolist()) == {PUSH, PICK_X, PICK_Y}
    for p in (PUSH, PICK_X, PICK_Y):  # the bearing and its offsets, for every primitive
        d = direc[prim == p]
        assert d[0] == pytest.approx(np.pi / 2) and d[1] == pytest.approx(np.pi / 2 + 0.2)
    assert np.all(lift[prim != PUSH] == cfg.ceiling.lifts[0])


class _Counting:
    """An engine that counts its runs and their rows."""

    def __init__(self, engine):
        self.engine, self.calls = engine, []

    def run(self, qpos, ctrl, **kw):
        self.calls.append(ctrl.shape)
        return self.engine.run(qpos, ctrl, **kw)


def test_easy_task1_gets_closer_than_doing_nothing_in_batched_rollouts(debug_cfg):
    from symjax.act.ceiling import candidates, greedy
    from symjax.act.tasks import Tests
    from symjax.sim.engine_cpu import CpuEngine
    from symjax.sim.scene import build_scene

    cfg = dataclasses.replace(debug_cfg, plan=dataclasses.replace(debug_cfg.plan, d_max=1))
    scene = build_scene("cube")
    start, goal = np.array([0.60, -0.05]), np.array([0.70, -0.05, scene.rest_z])  # 10 cm
    nan = np.full(1, np.nan)
    tests = Tests(1, start[None], goal[None], np.stack([nan, nan], 1), nan)
    engine = _Counting(CpuEngine(scene, cfg.sim.n_sub))
    try:
        (ep,) = greedy(cfg, tests, scene.rest_z, [(scene, engine, 0)], scene.home_qpos(start)[None])
    finally:
        engine.engine.close()
    error = np.linalg.norm(ep.final - goal)
    assert error < 0.5 * 0.10  # doing nothing leaves it 10 cm away
    assert len(ep.executed) == 1
    n_cand = len(candidates(np.zeros(3), goal, cfg, np.random.default_rng(0))[0])
    screens, reruns = engine.calls[0::2], engine.calls[1::2]
    # per step: every candidate in one full run, then the best `keep` cut at their t, all batched
    assert len(engine.calls) == 2 * len(screens) and len(screens) >= len(ep.executed)
    assert all(s == (n_cand, cfg.sim.T, 7) for s in screens)
    assert all(r == (cfg.ceiling.keep, cfg.sim.T + cfg.sim.epilogue_points, 7) for r in reruns)
    # every step's outcome is the replayed execution's: the simulator is the model
    replay = CpuEngine(scene, cfg.sim.n_sub)
    try:
        got = replay.run(np.stack(ep.start_qpos), np.stack(ep.ctrls)).qpos
    finally:
        replay.close()
    q = scene.obj_qpos
    assert got[:, q : q + 3] == pytest.approx(np.stack(ep.positions[1:]), abs=1e-9)


@pytest.mark.slow
def test_stage_rows_have_the_table_layout_and_render(debug_cfg):
    from symjax.act import ceiling
    from symjax.stages.check import problems
    from symjax.stages.report_tables import planning_table
    from symjax.stages.results import TaskTable

    cfg = dataclasses.replace(debug_cfg, plan=dataclasses.replace(debug_cfg.plan, d_max=1))
    r = ceiling.run_tests(cfg, "cube", "cpu")
    n = min(cfg.ceiling.tests, cfg.plan.tests_per_object)
    assert r["task1_errors_cm"].shape == r["task2_success"].shape == (1, n)
    assert len(r["records"]) == 2 * n
    for rec in r["records"]:
        for step in rec["steps"]:
            assert step["primitive"] in ("push", "pick_place_x", "pick_place_y")
            assert step["predicted"] == step["reached"]
    table = TaskTable()
    table.add("cube", "simulator", r)
    res = {"oracle_ceiling_stats": table.annotated()}
    assert not [p for p in problems(res, full=False) if "oracle_ceiling" in p]
    md = "\n".join(planning_table("Table II", res, ["cube"]))
    assert "| simulator planner (ceiling of the primitives) |" in md


@pytest.mark.parametrize(
    "change, field",
    [
        (dict(tests=0), "ceiling.tests"),
        (dict(keep=0), "ceiling.keep"),
        (dict(n_dir=-1), "ceiling.n_dir"),
        (dict(aim=(), n_dir=0), "ceiling.n_dir and ceiling.aim"),
        (dict(aim=(float("nan"),)), "ceiling.aim"),
        (dict(lifts=(0.5,)), "ceiling.lifts"),
        (dict(lifts=()), "ceiling.lifts"),
        (dict(tolerance=-0.01), "ceiling.tolerance"),
    ],
)
def test_bad_ceiling_values_are_refused(debug_cfg, change, field):
    from symjax.validate import ConfigError, check_values

    cfg = dataclasses.replace(debug_cfg, ceiling=dataclasses.replace(debug_cfg.ceiling, **change))
    with pytest.raises(ConfigError, match=field):
        check_values(cfg)


def test_every_preset_passes_its_own_ceiling_checks():
    from symjax.config import PRESETS
    from symjax.validate import check_ceiling

    for make in PRESETS.values():
        check_ceiling(make())
