"""What the console script says when things go wrong: `check` on hand-edited results, signals,
file-system errors, a bad environment. Each ends with one line and the documented exit code."""

import copy
import json
from pathlib import Path

import pytest

from symjax.stages import check
from tests.test_reproduce import symjax_cli

QUICK = Path(__file__).resolve().parents[1] / "results" / "quick" / "results.json"


def _set(res, path: tuple, value):
    """A copy of res with the value at `path` (keys and list indices) replaced."""
    if not path:
        return value
    out = copy.deepcopy(res)
    d = out
    for k in path[:-1]:
        d = d[k]
    d[path[-1]] = value
    return out


def _edit(res: dict, dotted: str, value) -> dict:
    """_set at a dotted path ("a.b.0": item 0 of the list at a.b)."""
    path, d = [], res
    for k in dotted.split("."):
        k = int(k) if isinstance(d, list) else k
        path.append(k)
        d = d[k] if isinstance(d, dict | list) and (isinstance(d, list) or k in d) else None
    return _set(res, tuple(path), value)


ONE = "task1_error_cm.cube.ours"  # a summary over one run (the quick preset runs once)
EDITS = [
    (f"{ONE}.mean", True, f"{ONE}.mean = True is no finite number"),
    (f"{ONE}.mean", 9.5, f"{ONE}.mean = 9.5 is not the mean of its runs"),
    (f"{ONE}.std", 1.5, f"{ONE}.std = 1.5 is not the spread of its runs"),
    (f"{ONE}.runs", [1.0, 2.0], f"{ONE}: 2 runs, the quick config runs 1 (plan.runs)"),
    (f"{ONE}.n", 99, f"{ONE}.n = 99, the quick config runs 100 tests"),
    (f"{ONE}.runs", "3.1", f"{ONE}.runs = '3.1' is no list"),
    (f"{ONE}.runs.0", "3.1", f"{ONE}.runs = ['3.1'] holds values that are no finite numbers"),
    (f"{ONE}.n", True, f"{ONE}.n = True is no test count"),
    ("effect_error_cm.ours.runs", [4.0, 4.0],
     "effect_error_cm.ours: 2 runs, the quick config trains 1 seed(s)"),
    ("task1_error_cm", [1, 2], "task1_error_cm: expected a section"),
    ("planner", [1, 2], "planner: expected a section"),
    ("planner.median_ms", "fast", "planner: median/p95 inconsistent"),
    ("timing_s.total", "1 h", "timing_s.total = '1 h'"),
    ("task_pvalues.task1.cube", "0.01", "task_pvalues.task1.cube = '0.01' is no probability"),
    ("fewshot.torus", "2", "fewshot.torus: expected {effect_symbol, ...}"),
    ("bit_ablation.4.plan_time_ms", "1", "bit_ablation.4.plan_time_ms = '1' is no time"),
    ("preset", ["quick"], "preset ['quick'] is none of"),
]  # fmt: skip


def test_the_committed_quick_results_pass():
    assert check.main(QUICK) == []


@pytest.mark.parametrize("where,value,needle", EDITS)
def test_check_names_each_edited_value(tmp_path, where, value, needle):
    path = tmp_path / "results.json"
    path.write_text(json.dumps(_edit(json.loads(QUICK.read_text()), where, value)))
    found = check.main(path)
    assert any(needle in line for line in found), found


def test_check_holds_counts_to_the_config_beside_the_results(tmp_path):
    """A run made with --plan.runs 2 records it in config.json: its summaries need two runs."""
    res = json.loads(QUICK.read_text())
    cfg = json.loads((QUICK.parent / "config.json").read_text())
    cfg["plan"]["runs"] = 2
    (tmp_path / "config.json").write_text(json.dumps(cfg))
    (tmp_path / "results.json").write_text(json.dumps(res))
    found = check.main(tmp_path / "results.json")
    assert f"{ONE}: 1 runs, the quick config runs 2 (plan.runs)" in found


def _nodes(x, path=()):
    """Every path into x, below the top level through the first item of each dict and list only
    (the others have its layout)."""
    yield path
    items = (
        list(x.items())
        if isinstance(x, dict)
        else list(enumerate(x))
        if isinstance(x, list)
        else []
    )
    for k, v in items if not path else items[:1]:
        yield from _nodes(v, (*path, k))


def test_check_never_fails_on_a_value_of_another_type():
    """Every section and value of the quick results, in turn, replaced by each JSON type: check
    lists problems and never raises."""
    res = json.loads(QUICK.read_text())
    cfg = check.run_config(QUICK, res)
    for path in _nodes(res):
        for value in ("x", [], True, None, {}, -1):
            edited = _set(res, path, value)
            assert isinstance(check.problems(edited, cfg=cfg), list)
            if isinstance(edited, dict):
                check.acting_problems(edited)


def test_check_through_the_console_lists_problems(tmp_path):
    path = tmp_path / "results.json"
    path.write_text("[1, 2]")
    res = symjax_cli("check", str(path))
    assert res.returncode == 1, res.stderr
    assert (
        res.stderr == "results check: results: expected a JSON object {key: section}, got [1, 2]\n"
    )
    assert res.stdout == f"{path}: 1 problem(s)\n"
