"""`symjax check --compare A B`: the verdict of each number of two results.json, on small
hand-made dicts and through the console script on edited copies of the committed quick run."""

import json
from pathlib import Path

import pytest

from symjax.stages import compare
from tests.test_faults import refused
from tests.test_reproduce import symjax_cli

ROOT = Path(__file__).resolve().parents[1]
QUICK = ROOT / "results" / "quick" / "results.json"


def _s(mean, ci=None, runs=None) -> dict:
    d = {"mean": mean, "std": 0.0, "runs": runs or [mean]}
    return d | ({"ci95": list(ci)} if ci else {})


def _res(cube, ball=None, effect=None) -> dict:
    t1 = {"cube": {"ours": cube}} | ({"ball": {"ours": ball}} if ball else {})
    return {"preset": "quick", "task1_error_cm": t1} | (
        {"effect_error_cm": {"ours": effect}} if effect else {}
    )


def test_intervals_are_ci95_else_the_t_interval_over_runs():
    assert compare.interval(_s(5.0, (4.0, 6.0))) == (4.0, 6.0)
    lo, hi = compare.interval(_s(2.0, runs=[1.0, 3.0]))
    assert lo < 1.0 and hi > 3.0  # t with one degree of freedom: wide
    assert compare.interval(_s(2.0)) is None  # one run, no ci95


def test_verdicts():
    a = _s(5.0, (4.0, 6.0))
    assert compare.verdict(a, _s(5.0, (4.0, 6.0))) == "same"
    assert compare.verdict(a, _s(9.0, (7.0, 11.0))) == "differs"  # clearly apart
    assert compare.verdict(a, _s(6.5, (5.5, 7.5))) == "overlaps"  # apart, intervals overlap
    assert compare.verdict(a, _s(6.0, (6.0, 6.0))) == "overlaps"  # touching counts as overlap
    assert compare.verdict(_s(1.0), _s(2.0)) == "no interval"
    assert compare.verdict(a, None) == "only in A"
    assert compare.verdict(None, a) == "only in B"


def test_compare_lists_every_number_of_either_file():
    a = _res(_s(5.0, (4.0, 6.0)), ball=_s(50.0, (40.0, 60.0)), effect=_s(4.0))
    b = _res(_s(20.0, (18.0, 22.0)), effect=_s(4.0))
    rows = {name: v for name, _, _, v in compare.compare(a, b)}
    assert rows == {
        "effect_error_cm.ours": "same",
        "task1_error_cm.ball.ours": "only in A",
        "task1_error_cm.cube.ours": "differs",
    }
    lines = compare.report(compare.compare(a, b))
    assert len(lines) == 4 and lines[-1].startswith("3 numbers: 1 differ beyond")
    assert "A 5.000 [4.000, 6.000]  B 20.000 [18.000, 22.000]  differs" in lines[2]


def test_numbers_reads_every_summary_table():
    res = json.loads(QUICK.read_text())
    names = compare.numbers(res)
    for key in ("effect_error_cm.ours", "task1_error_cm.cube.ours",
                "task2_success_pct.cube.diffusion_policy", "do_nothing.task1_error_cm.cube",
                "oracle_ceiling_stats.task2_success_pct.cube.oracle"):  # fmt: skip
        assert key in names, key


@pytest.mark.slow  # ~15 s; test_files_that_cannot_be_compared_are_refused runs the console
def test_the_console_script_flags_an_edited_number(tmp_path):
    res = json.loads(QUICK.read_text())
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps(res))
    cube = res["task1_error_cm"]["cube"]["ours"]
    cube["mean"] += 20.0
    cube["runs"] = [cube["mean"]]
    cube["ci95"] = [x + 20.0 for x in cube["ci95"]]
    b.write_text(json.dumps(res))
    same = symjax_cli("check", "--compare", str(a), str(a))
    assert same.returncode == 0, same.stderr
    assert " 0 differ beyond" in same.stdout.splitlines()[-1]
    got = symjax_cli("check", "--compare", str(a), str(b))
    assert got.returncode == 1, got.stderr
    differ = [x for x in got.stdout.splitlines() if x.endswith(" differs")]
    assert len(differ) == 1 and differ[0].startswith("task1_error_cm.cube.ours "), got.stdout
    assert got.stdout.splitlines()[-1].split()[2] == "1"  # "N numbers: 1 differ beyond ..."


def test_files_that_cannot_be_compared_are_refused(tmp_path):
    paper = tmp_path / "paper.json"
    paper.write_text(json.dumps({"preset": "paper"}))
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    for other, words in ((bad, "is not JSON"), (tmp_path / "none.json", "cannot read"),
                         (paper, "of paper")):  # fmt: skip
        with pytest.raises(compare.CompareError, match=words):
            compare.main(QUICK, other)
    # through the console script: one line, exit 2
    refused(symjax_cli("check", "--compare", str(QUICK), str(paper)), "preset quick", "paper")
