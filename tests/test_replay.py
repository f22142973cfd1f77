"""`symjax plan --test K [--run R]` replays test K of a tasks stage's run: its flag checks, and
on the shipped quick agent the score its results.json recorded for that test."""

import argparse
import json
import re
from pathlib import Path

import pytest

from symjax.config import get_config
from tests.test_faults import refused
from tests.test_reproduce import symjax_cli

ROOT = Path(__file__).resolve().parents[1]
AGENT = "results/quick/plan/agent"
RECORDED = ROOT / "results" / "quick" / "plan" / "results.json"


def _flags(seed=None, test=None, run=None) -> argparse.Namespace:
    return argparse.Namespace(seed=seed, test=test, run=run)


def test_which_test_picks_the_stages_row_or_a_set_of_its_own():
    from symjax.cli_commands import _which_test

    cfg = get_config("quick")
    n = cfg.plan.tests_per_object
    assert _which_test(_flags(), cfg) == (1, 0, None)
    assert _which_test(_flags(seed=4), cfg) == (1, 4, None)
    assert _which_test(_flags(test=3), cfg) == (n, 0, 3)
    assert _which_test(_flags(test=n - 1, run=0), cfg) == (n, 0, n - 1)


@pytest.mark.parametrize(
    "flags, words",
    [
        (dict(seed=1, test=3), "--seed and --test conflict"),
        (dict(run=0), "--run R needs --test K"),
        (dict(test=100), "--test 100 is out of range: this agent's config runs tests 0 to 99"),
        (dict(test=-1), "0 to 99"),
        (dict(test=0, run=1), "--run 1 is out of range"),
    ],
)
def test_conflicting_or_out_of_range_flags_are_refused(flags, words):
    """On the quick preset's 100 tests per object and task and its one run."""
    from symjax.cli_commands import _which_test

    assert get_config("quick").plan.tests_per_object == 100

    with pytest.raises(ValueError, match=re.escape(words)):
        _which_test(_flags(**flags), get_config("quick"))


def test_the_console_script_refuses_seed_with_test_in_one_line(tmp_path):
    out = tmp_path / "p"
    res = symjax_cli("plan", "--agent", AGENT, "--test", "3", "--seed", "1", "--out", str(out),
                     cwd=ROOT)  # fmt: skip
    refused(res, "--seed and --test conflict")
    assert not out.exists()


def test_the_replayed_tests_share_the_stages_rows():
    """Test K of a replay is row K of the set run_tests draws, for both tasks (Task 2 draws the
    target heights for all n tests first)."""
    import numpy as np

    from symjax.act.tasks import task1_tests, task2_tests

    cfg = get_config("quick")
    for draw in (task1_tests, task2_tests):
        full = draw(cfg, 20, 0, 0.025)
        one = full.take([7])
        assert np.array_equal(one.goal[0], full.goal[7])
        assert np.array_equal(one.start[0], full.start[7])


@pytest.mark.slow  # ~25 s a test on a 2-core CPU: imports, the agent, one planned execution
@pytest.mark.parametrize("task, obj, k", [(1, "cube", 3), (2, "block_x", 7)])
def test_a_replayed_test_prints_the_score_the_stage_recorded(task, obj, k, tmp_path):
    res = symjax_cli("plan", "--agent", AGENT, "--task", str(task), "--object", obj, "--test",
                     str(k), "--out", str(tmp_path / "p"), "--quiet", cwd=ROOT)  # fmt: skip
    assert res.returncode == 0, res.stderr[-2000:]
    want = json.loads(RECORDED.read_text())["per_test"][f"task{task}"][obj]["ours"][0][k]
    key = f"per_test.task{task}.{obj}.ours[0][{k}] = "
    line = next(x for x in res.stdout.splitlines() if x.startswith(key))
    assert json.loads(line[len(key) :].split()[0]) == want, line
