"""Per-test records: every test of a stage, in order, with what it planned, executed and scored."""

import json

import numpy as np
import pytest

from symjax.act.records import episode_records, with_method
from symjax.act.tasks import task1_tests, task2_tests
from symjax.io import read_jsonl, write_jsonl
from symjax.planning.domain import PlanResult


class _Ep:
    """An executed episode as `execute` leaves it: one plan, two steps."""

    def __init__(self, start, goal):
        p = np.asarray(start, np.float64)
        mid, end = p + [0.1, 0, 0], p + [0.2, 0.01, 0]
        plan = PlanResult([(3, 50), (7, 20)], np.stack([p, mid, end]), True, 0.004, 0.3, 12, "ok")
        self.z_o, self.plans, self.executed = 2, [(0, None, plan)], [(3, 50), (7, 20)]
        self.predicted, self.positions = [p, mid, end], [p, mid + 0.001, end + 0.002]
        self.final = self.positions[-1]


@pytest.mark.parametrize("task", [1, 2])
def test_records_hold_the_test_the_plan_the_steps_and_the_score(debug_cfg, task):
    tests = (task1_tests if task == 1 else task2_tests)(debug_cfg, 3, 0, 0.025)
    starts = np.concatenate([tests.start, np.full((3, 1), 0.025)], 1)
    eps = [_Ep(s, g) for s, g in zip(starts, tests.goal, strict=True)]
    final = np.stack([e.final for e in eps])
    res = {"task": task, "object": "cube", "tests": tests, "episodes": eps}
    if task == 1:
        res["errors_cm"] = 100 * np.linalg.norm(final - tests.goal, axis=1)
    else:
        res["success"] = np.array([True, False, True])
    recs = with_method(episode_records(res, run=1), "ours")
    assert [r["test"] for r in recs] == [0, 1, 2] and {r["run"] for r in recs} == {1}
    r = recs[1]
    assert r["method"] == "ours" and r["task"] == task and r["object"] == "cube"
    assert r["start"] == np.round(tests.start[1], 4).tolist()
    assert r["goal"] == np.round(tests.goal[1], 4).tolist()
    assert r["plans"][0]["steps"] == [[3, 50], [7, 20]] and r["plans"][0]["drift_cm"] is None
    assert [(s["z_a"], s["t"]) for s in r["steps"]] == [(3, 50), (7, 20)]
    assert r["steps"][1]["reached"] == np.round(eps[1].positions[2], 4).tolist()
    assert r["final"] == np.round(final[1], 4).tolist()
    if task == 1:
        assert r["error_cm"] == round(float(res["errors_cm"][1]), 3) and "target_xy" not in r
    else:
        assert r["stacked"] is False and r["target_height"] == float(tests.target_height[1])


def test_records_round_trip_and_a_bad_line_is_named(tmp_path):
    recs = [{"task": 1, "test": k, "error_cm": 1.5 * k} for k in range(3)]
    path = write_jsonl(tmp_path / "sub" / "tests.jsonl", recs)
    assert read_jsonl(path) == recs
    assert len(path.read_text().splitlines()) == 3
    path.write_text(path.read_text() + '{"task": 1, "te\n')
    with pytest.raises(ValueError, match=r"tests.jsonl:4 is not a JSON record"):
        read_jsonl(path)
    json.loads(path.read_text().splitlines()[0])
