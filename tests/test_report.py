"""The report: 95 % intervals against hand-worked values, the do-nothing row, empty-plan notes,
the checker's new keys, the figures, and assemble() end to end on a synthetic run folder."""

import json

import numpy as np
import pytest


def test_wilson_interval_matches_the_hand_worked_bounds():
    from symjax.stages.stats import wilson_interval

    # z = 1.959964, z^2 = 3.841459; 0 of 20: upper bound z^2 / (n + z^2) = 3.841459 / 23.841459
    assert wilson_interval(0, 20) == pytest.approx((0.0, 0.161125), abs=1e-6)
    # 10 of 20: centre 0.5, half z sqrt(0.0125 + z^2 / 1600) / (1 + z^2 / 20) = 0.200702
    assert wilson_interval(10, 20) == pytest.approx((0.299298, 0.700702), abs=1e-6)
    assert wilson_interval(20, 20) == pytest.approx((1 - 0.161125, 1.0), abs=1e-6)
    # at 0 or n successes the interval starts (ends) at the rate itself, whatever the rounding
    # of the bound there (a bar's error bars are never negative)
    for n in (1, 7, 20, 100, 300, 1000):
        assert wilson_interval(0, n)[0] == 0.0 and wilson_interval(n, n)[1] == 1.0
        lo, hi = wilson_interval(1, n)
        assert lo <= 1 / n <= hi
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def test_t_interval_matches_the_hand_worked_bounds():
    from symjax.stages.stats import error_interval, t_interval

    # mean 3, s = sqrt(2.5), se = 0.707107, t(0.975, 4) = 2.776445: half width 1.963243
    assert t_interval([1, 2, 3, 4, 5]) == pytest.approx((1.036757, 4.963243), abs=1e-6)
    # two values: se = 1, t(0.975, 1) = 12.706205
    assert t_interval([2, 4]) == pytest.approx((-9.706205, 15.706205), abs=1e-6)
    assert t_interval([7.0]) is None  # one value has no spread
    # runs are pooled: two runs of tests are one sample of their tests
    pooled = error_interval([[1, 2, 3], [3, 4, 5]])
    assert pooled["n"] == 6 and pooled["ci95"] == pytest.approx(t_interval([1, 2, 3, 3, 4, 5]))
    assert error_interval([[4.0]]) == {"n": 1}


def test_success_interval_is_wilson_in_percent_over_pooled_tests():
    from symjax.stages.stats import success_interval, wilson_interval

    got = success_interval([[True, False, False], [False, False, True]])
    assert got["n"] == 6
    assert got["ci95"] == pytest.approx([100 * b for b in wilson_interval(2, 6)])


def test_do_nothing_scores_the_start_of_the_stages_own_tests(debug_cfg):
    from symjax.act.tasks import task1_tests, task2_tests
    from symjax.sim.scene import build_scene
    from symjax.stages.do_nothing import do_nothing, main

    cube = build_scene("cube")
    r = do_nothing(debug_cfg, cube, runs=2, n=3)
    assert r["task1_errors_cm"].shape == r["task2_success"].shape == (2, 3)
    for run in range(2):  # run r draws test seed r, as run_tests does
        t = task1_tests(debug_cfg, 3, run, cube.rest_z)
        want = 100 * np.linalg.norm(t.start - t.goal[:, :2], axis=1)
        assert r["task1_errors_cm"][run] == pytest.approx(want)
    # every Task 1 goal lies 25-45 cm from its start; no start is on top of its target
    assert np.all((r["task1_errors_cm"] >= 25) & (r["task1_errors_cm"] <= 45))
    assert not r["task2_success"].any()
    assert task2_tests(debug_cfg, 3, 0, 0.025).target_xy.shape == (3, 2)
    res = main(debug_cfg, ["cube"])
    d = res["task1_error_cm"]["cube"]
    assert d["n"] == debug_cfg.plan.runs * debug_cfg.plan.tests_per_object
    assert d["ci95"][0] <= d["mean"] <= d["ci95"][1]
    s = res["task2_success_pct"]["cube"]
    assert s["mean"] == 0.0 and s["ci95"][0] == 0.0 and 0 < s["ci95"][1] < 100


def _summary(per_test, success=False, empty=None):
    from symjax.stages.stats import error_interval, success_interval, summary

    v = np.asarray(per_test, float)
    scale = 100.0 if success else 1.0
    d = summary(scale * v.mean(axis=1)) | (success_interval if success else error_interval)(v)
    return d | ({"empty_plans": empty} if empty is not None else {})


def _results():
    ours1, ours2 = _summary([[4.0, 6.0, 5.0, 5.0]]), _summary([[1, 0, 1, 0]], True)
    nothing1, nothing2 = _summary([[30.0, 31.0, 29.0, 33.0]]), _summary([[0, 0, 0, 0]], True)
    return {
        "schema_version": 1,
        "preset": "debug",
        "backend": "cpu",
        "device": "cpu",
        "timing_s": {"total": 1.0},
        "effect_error_cm": {"ours": {"mean": 4.3, "std": 0.0, "runs": [4.3], "n": 1}},
        "effect_error_pvalues": {},
        "task1_error_cm": {
            "cube": {"ours": ours1, "diffusion_policy": _summary([[30.0, 20.0, 25.0, 26.0]])},
            "torus": {"ours": ours1, "visual": nothing1 | {"empty_plans": 4}},
        },
        "task2_success_pct": {
            "cube": {"ours": ours2},
            "torus": {"ours": ours2, "visual": nothing2 | {"empty_plans": 4}},
        },
        "oracle_ceiling_stats": {
            "task1_error_cm": {"cube": {"ik": ours1, "oracle": ours1}},
            "task2_success_pct": {"cube": {"ik": ours2, "oracle": ours2}},
        },
        "do_nothing": {
            "task1_error_cm": {"cube": nothing1, "torus": nothing1},
            "task2_success_pct": {"cube": nothing2, "torus": nothing2},
        },
        "fewshot": {
            "torus": {
                "effect_symbol": 1,
                "visual_symbol": 2,
                "nearest_seen_by_effect": "cube",
                "nearest_seen_by_visual": "ball",
            }
        },
    }


def test_report_prints_intervals_do_nothing_and_empty_plans_never_a_zero_std():
    from symjax.stages.report import render_report

    res = _results()
    md = render_report(res, None, None, {"fewshot": res["fewshot"]})
    assert "± 0.00" not in md and "4.30 (1 seed)" in md
    assert "Mean over n = 4 tests" in md
    lo, hi = res["task1_error_cm"]["cube"]["ours"]["ci95"]
    assert f"| cube | ours | 5.00 [{lo:.2f}, {hi:.2f}] | 4.49 |" in md
    assert "| Diffusion Policy (image) |" in md and "| 5.09 |" in md  # beside the paper's DP
    assert md.count("| do nothing | 30.75 [") == 2  # Table II and Table III
    assert "| ours, visual symbol |" in md
    assert "planned nothing in 4/4 tests of each task" in md
    assert "30.75 (planned nothing)" in md  # the few-shot table says it too
    assert "| ours, IK execution (ceiling) |" in md


def test_a_baseline_no_better_than_doing_nothing_gets_no_p_value():
    from symjax.stages.report import render_report

    def dp_row(md: str) -> list[str]:
        line = next(x for x in md.splitlines() if "| Diffusion Policy (image) |" in x)
        return [c.strip() for c in line.split("|")]

    res = _results()
    res["task_pvalues"] = {"task1": {"cube": 0.0123}, "task2": {"cube": 0.0456}}
    res["task2_success_pct"]["cube"]["diffusion_policy"] = _summary([[0, 0, 0, 0]], True)
    cells = dp_row(render_report(res, None, None, {"fewshot": res["fewshot"]}))
    # Task 1: 25.25 cm against 30.75 for doing nothing, compared; Task 2: 0 % as doing nothing
    assert cells[5] == "0.0123" and cells[8] == "n/c"
    res["task1_error_cm"]["cube"]["diffusion_policy"] = _summary([[31.0, 32.0, 30.0, 34.0]])
    cells = dp_row(render_report(res, None, None, {"fewshot": res["fewshot"]}))
    assert cells[5] == "n/c"


def test_checker_accepts_the_interval_keys_and_names_broken_ones():
    from symjax.stages.check import problems

    assert problems(_results(), full=False) == []
    bad = _results()
    bad["task1_error_cm"]["cube"]["ours"]["ci95"] = [7.0, 9.0]  # misses the mean 5
    bad["task2_success_pct"]["torus"]["visual"]["empty_plans"] = 9  # of 4 tests
    bad["do_nothing"]["task2_success_pct"]["cube"]["ci95"] = [-1.0, 50.0]
    bad["oracle_ceiling_stats"]["task1_error_cm"]["cube"]["guess"] = _summary([[1.0, 2.0]])
    bad["task1_error_cm"]["cube"]["ours"]["n"] = 0
    found = "\n".join(problems(bad, full=False))
    for needle in (
        "task1_error_cm.cube.ours.ci95 = [7.0, 9.0] does not hold the mean",
        "task2_success_pct.torus.visual.empty_plans = 9",
        "do_nothing.task2_success_pct.cube.ci95 = [-1.0, 50.0] outside [0, 100.0]",
        "unknown method 'guess'",
        "task1_error_cm.cube.ours.n = 0",
    ):
        assert needle in found, found


def test_distinct_colours_give_every_symbol_its_own_colour():
    from symjax.stages.figures import distinct_colours

    for n in (5, 20, 32, 64):
        colours = distinct_colours(n)
        assert len(colours) == n and len(set(colours)) == n


def _metrics(path, rows):
    path.mkdir(parents=True, exist_ok=True)
    (path / "metrics.jsonl").write_text("\n".join(json.dumps(r) for r in rows) + "\n")


def _fake_run(root):
    """A run folder with the stage outputs the report reads (synthetic numbers)."""
    (root / "plan").mkdir(parents=True)
    per1 = [[5.0, 7.0]]
    plan = {
        "task1_error_cm": {"cube": {"ours": _summary(per1)}},
        "task2_success_pct": {"cube": {"ours": _summary([[1, 0]], True)}},
        "per_test": {"task1": {"cube": {"ours": per1}}, "task2": {"cube": {"ours": [[1, 0]]}}},
        "empty_plans": {"task1": {"cube": {"ours": [1]}}, "task2": {"cube": {"ours": [0]}}},
        "planner": {"median_ms": 1.0, "p95_ms": 2.0, "expansions_median": 3.0},
    }
    (root / "plan" / "results.json").write_text(json.dumps(plan))
    stages = {"tasks": {"done": True, "seconds": 5.0, "plan_s": 1.0, "tasks_s": 5.0}}
    (root / "stages.json").write_text(json.dumps(stages))
    _metrics(
        root / "train" / "ours",
        [{"epoch": e, "stage": st, "train_loss": [1.0 / e], "val_loss": [1.2 / e]}
         for e, st in ((1, 1), (2, 1), (3, 2))],
    )  # fmt: skip
    _metrics(root / "plan" / "agent" / "cnmp", [{"epoch": e, "train_nll": 5.0 - e} for e in (1, 2)])
    _metrics(
        root / "baseline" / "dp",
        [{"epoch": e, "step": 10 * e, "train_loss": 1.0 / e, "val_loss": 0.9 / e,
          "val_loss_ema": 0.8 / e} for e in (1, 2)],
    )  # fmt: skip


def test_assemble_writes_intervals_do_nothing_and_the_figures(debug_cfg, tmp_path):
    from symjax.stages.check import problems
    from symjax.stages.figures import find_metrics
    from symjax.stages.report import CHART, CURVES, assemble

    _fake_run(tmp_path)
    assert {k: len(v) for k, v in find_metrics(tmp_path).items()} == {"effect": 1, "cnmp": 1,
                                                                     "dp": 1}  # fmt: skip
    res = assemble(debug_cfg, tmp_path, device="cpu")
    ours = res["task1_error_cm"]["cube"]["ours"]
    assert ours["n"] == 2 and ours["empty_plans"] == 1
    assert ours["ci95"] == pytest.approx([6.0 - 12.706205, 6.0 + 12.706205], abs=1e-5)
    assert res["task2_success_pct"]["cube"]["ours"]["empty_plans"] == 0
    nothing = res["do_nothing"]["task1_error_cm"]["cube"]
    assert nothing["n"] == debug_cfg.plan.runs * debug_cfg.plan.tests_per_object
    assert problems(res, full=False) == []
    assert {CHART, CURVES} <= set(res["figures"])
    assert (tmp_path / "figures" / CHART).stat().st_size > 0
    assert (tmp_path / "figures" / CURVES).stat().st_size > 0
    md = (tmp_path / "report.md").read_text()
    assert f"(figures/{CHART})" in md and f"(figures/{CURVES})" in md
    assert "| do nothing |" in md and "planned nothing in 1/2 Task 1 tests" in md
    assert json.loads((tmp_path / "results.json").read_text())["do_nothing"] == res["do_nothing"]


def test_chart_bars_are_the_table_rows_and_the_papers_values():
    from symjax.stages.figures import chart_entries, planning_chart

    res = _results()
    cube = chart_entries(res, "task1", "cube")
    assert set(cube) == {"ours", "diffusion_policy", "ik", "oracle", "do_nothing", "paper_ours",
                         "paper_diffusion_policy"}  # fmt: skip
    assert cube["paper_ours"] == (4.49, None) and cube["paper_diffusion_policy"] == (5.09, None)
    assert cube["ours"] == (5.0, tuple(res["task1_error_cm"]["cube"]["ours"]["ci95"]))
    torus = chart_entries(res, "task2", "torus")
    assert torus["paper_ours"] == (56.33, None) and "ik" not in torus
    assert planning_chart(res, [], None) is None


def test_a_symbol_no_seen_object_carries_is_named_so():
    from symjax.stages.report_tables import _symbol

    f = {"visual_symbol": 4, "nearest_seen_by_visual": "cube", "visual_symbol_carriers": []}
    assert _symbol(f, "visual") == "4 (no seen object's; closest: cube)"
    f["visual_symbol_carriers"] = ["cube"]
    assert _symbol(f, "visual") == "4 (cube)"
    del f["visual_symbol_carriers"]  # results made before carriers were recorded
    assert _symbol(f, "visual") == "4 (cube)"


def _t2(final, stacked=False, steps=((0.6, 0.0, 0.2),), plans=True, h=0.06, rest=0.03):
    """A Task 2 record with the target at (0.6, 0) of height h, the object resting at `rest`."""
    from symjax.act.tasks import DROP_RANGE

    goal = [0.6, 0.0, h + rest + sum(DROP_RANGE) / 2]
    return {"method": "ours", "object": "cube", "task": 2, "stacked": stacked, "final": final,
            "target_xy": [0.6, 0.0], "target_height": h, "goal": goal,
            "plans": [{}] if plans else [],
            "steps": [{"predicted": list(p), "reached": final} for p in steps]}  # fmt: skip


def test_task2_outcomes_class_every_way_an_object_can_end():
    from symjax.stages.outcomes import OUTCOMES, outcome, task2_outcomes

    cases = {
        "stacked": _t2([0.6, 0.0, 0.09], stacked=True),
        "over the target, off its top": _t2([0.61, 0.01, 0.15]),  # still held above it
        "beside the target": _t2([0.68, 0.0, 0.03]),  # 4 cm past the footprint's edge
        "on the table, away": _t2([0.75, 0.0, 0.03]),
        "off the table": _t2([0.2, 0.0, -0.7]),
        "elsewhere": _t2([0.66, 0.0, 0.05]),  # leaning on the target's side
        "nothing executed": _t2([0.5, 0.0, 0.03], steps=()),
    }
    assert set(cases) == set(OUTCOMES)
    assert {c: outcome(r) for c, r in cases.items()} == {c: c for c in cases}
    # a policy that does not plan has no steps, and is classed by where its object ended
    assert outcome(_t2([0.75, 0.0, 0.03], steps=(), plans=False)) == "on the table, away"
    recs = list(cases.values()) + [_t2([0.6, 0.0, 0.09], stacked=True) | {"object": "ball"}]
    out = task2_outcomes(recs + [{"task": 1, "method": "ours", "object": "cube"}])
    cube = out["ours"]["cube"]
    assert cube["n"] == 7 and sum(cube["outcomes"].values()) == 7
    assert out["ours"]["ball"]["outcomes"] == {"stacked": 1}
    # horizontal misses of the six tests that executed: 0 (stacked at its prediction), 1.41,
    # 8, 15, 40 and 6 cm: the median is 7
    assert cube["last_step_miss_cm"] == pytest.approx(7.0)


def test_checker_names_outcome_counts_that_do_not_add_up():
    from symjax.stages.check import outcome_problems

    good = {"ours": {"cube": {"n": 3, "outcomes": {"stacked": 1, "beside the target": 2},
                              "last_step_miss_cm": 2.5}}}  # fmt: skip
    assert outcome_problems(good) == []
    bad = json.loads(json.dumps(good))
    bad["ours"]["cube"]["n"] = 4
    assert "do not sum to n = 4" in outcome_problems(bad)[0]
    bad["ours"]["cube"] |= {"n": 3, "last_step_miss_cm": True}
    assert outcome_problems(bad) == ["task2_outcomes.ours.cube.last_step_miss_cm = True"]
    assert "not {n, outcomes" in outcome_problems({"ours": {"cube": [1]}})[0]
    assert outcome_problems([1]) != []


def test_seed_table_prints_each_primitive_under_its_own_heading():
    from symjax.sim.primitives import PRIMITIVES
    from symjax.stages.report_tables import COLUMN_PRIMITIVES, seed_table

    assert COLUMN_PRIMITIVES == PRIMITIVES
    seed = {"seed": 0, "effect_error_cm": 4.0, "distinct_object_symbols": 5,
            "stage1": {"collapsed": False}, "layout_floor_cm": 3.5, "direction_floor_cm": 2.3,
            # sorted by name, as results.json holds them
            "action_codes_per_primitive": {"pick_place_x": 12, "pick_place_y": 9, "push": 8},
            "direction_resultant": {"pick_place_x": 0.9, "pick_place_y": 0.8, "push": 0.7},
            "start_r2": {"pick_place_x": 0.5, "push": 0.1}}  # fmt: skip
    row = [ln for ln in seed_table({"ours": [seed]}) if ln.startswith("| ours")][0]
    assert "| 8 / 12 / 9 |" in row and "| 0.70 / 0.90 / 0.80 |" in row
    assert "| 0.10 / 0.50 / — |" in row  # a primitive the seed lacks
    assert "(push / pick-X / pick-Y)" in seed_table({"ours": [seed]})[1]
