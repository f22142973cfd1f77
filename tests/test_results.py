"""The shared task-table schema: what the stages write is what the report and `check` read."""

import json

import numpy as np

from symjax.stages.check import problems
from symjax.stages.results import TaskTable, table_problems
from symjax.stages.stats import error_interval, success_interval, summary


def _run(seed: int, runs: int = 2, n: int = 5) -> dict:
    rng = np.random.default_rng(seed)
    steps = rng.integers(0, 3, (runs, n))
    return {
        "task1_errors_cm": rng.uniform(0, 40, (runs, n)),
        "task2_success": rng.random((runs, n)) < 0.5,
        "task1_steps": steps,
        "task2_steps": steps[::-1],
    }


def test_add_summarises_runs_and_keeps_every_test():
    r = _run(0)
    t = TaskTable()
    t.add("cube", "ours", r)
    d1 = t.tables["task1_error_cm"]["cube"]["ours"]
    assert d1 == summary(r["task1_errors_cm"].mean(axis=1))
    d2 = t.tables["task2_success_pct"]["cube"]["ours"]
    assert d2 == summary(100.0 * r["task2_success"].mean(axis=1))
    assert t.per_test["task1"]["cube"]["ours"] == r["task1_errors_cm"].round(3).tolist()
    assert t.per_test["task2"]["cube"]["ours"] == r["task2_success"].tolist()
    assert t.empty["task1"]["cube"]["ours"] == (r["task1_steps"] == 0).sum(axis=1).tolist()


def test_annotated_intervals_come_from_the_saved_tests():
    r = _run(1)
    t = TaskTable()
    t.add("cube", "ours", r)
    ann = t.annotated()
    e = ann["task1_error_cm"]["cube"]["ours"]
    assert e["ci95"] == error_interval(r["task1_errors_cm"].round(3))["ci95"]
    assert e["n"] == 10
    assert e["empty_plans"] == int((r["task1_steps"] == 0).sum())
    s = ann["task2_success_pct"]["cube"]["ours"]
    assert s["ci95"] == success_interval(r["task2_success"])["ci95"]
    assert "ci95" not in t.tables["task1_error_cm"]["cube"]["ours"]  # annotated() copies


def test_json_round_trip_and_merge_of_stages():
    a, b = TaskTable(), TaskTable()
    a.add("cube", "ours", _run(2))
    b.add("cube", "diffusion_policy", {k: v for k, v in _run(3).items() if "steps" not in k})
    b.add("torus", "visual", _run(4))
    a_json = json.loads(json.dumps(a.to_json()))
    assert TaskTable.from_json(a_json).annotated() == a.annotated()
    m = TaskTable.merged([a_json, None, json.loads(json.dumps(b.to_json()))])
    assert set(m.tables["task1_error_cm"]["cube"]) == {"ours", "diffusion_policy"}
    assert m.per_test["task2"]["torus"]["visual"] == b.per_test["task2"]["torus"]["visual"]
    assert "diffusion_policy" not in m.empty["task1"]["cube"]  # no plans, no empty count
    assert table_problems("", m.annotated(), ("ours", "diffusion_policy", "visual")) == []


def test_table_problems_name_broken_entries():
    t = TaskTable()
    t.add("cube", "ours", _run(5))
    good = t.annotated()
    assert table_problems("", good, ("ours",)) == []
    bad = json.loads(json.dumps(good))
    bad["task1_error_cm"]["cube"]["ours"]["mean"] = True
    bad["task2_success_pct"]["cube"]["ours"]["runs"] = "x"
    bad["task2_success_pct"]["ball"] = ["no", "section"]
    out = table_problems("", bad, ("ours",))
    assert "task1_error_cm.cube.ours.mean = True is no finite number" in out
    assert any("task2_success_pct.cube.ours.runs" in p for p in out)
    assert any("task2_success_pct.ball: expected {method: summary}" in p for p in out)
    assert table_problems("", good, ("visual",)) == [
        "task1_error_cm.cube: unknown method 'ours'",
        "task2_success_pct.cube: unknown method 'ours'",
    ]


def test_check_reads_the_same_schema():
    t = TaskTable()
    t.add("cube", "ours", _run(6))
    res = {"schema_version": 1, "preset": "debug", "backend": "cpu", "device": "cpu"}
    res |= {"timing_s": {}} | t.annotated()
    assert problems(res, full=False) == []
    res["task1_error_cm"]["cube"]["ours"]["ci95"] = [50.0, 60.0]
    assert problems(res, full=False) == [
        f"task1_error_cm.cube.ours.ci95 = [50.0, 60.0] does not hold the mean "
        f"{res['task1_error_cm']['cube']['ours']['mean']}"
    ]
