"""The Table I, CNMP and bit-ablation schema: files round-trip, the shipped run reassembles byte
for byte, and `check` names each broken value of their sections in one line."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

from symjax.io import write_json
from symjax.stages.check import problems
from symjax.stages.schema import (
    AblationRow,
    BitAblation,
    CnmpResults,
    TableOne,
    VariantErrors,
    ablation_problems,
    cnmp_problems,
    effect_problems,
)

ROOT = Path(__file__).resolve().parents[1]
QUICK = ROOT / "results" / "quick"


def _seed(seed: int, err: float) -> dict:
    return {
        "seed": seed,
        "effect_error_cm": err,
        "effect_mae_cm": err / 3,
        "distinct_object_symbols": 4,
        "action_codes_per_primitive": {"push": 8, "pick_place_x": 12, "pick_place_y": 12},
        "stage1": {"codes": {"push": [3, 1]}, "collapsed": False},
    }


def _table_one() -> TableOne:
    s = {"mean": 4.0, "std": 0.7071067811865476, "runs": [3.5, 4.5]}
    return TableOne(
        preset="debug",
        effect_error_cm={"ours": s, "single_stage": s},
        effect_mae_cm={"ours": s, "single_stage": s},
        effect_error_pvalues={"single_stage": 0.3},
        symbols={"ours": {"distinct_z_o": 4}},
        per_seed={v: [_seed(0, 3.5), _seed(1, 4.5)] for v in ("ours", "single_stage")},
        figures=["learned_effects_cube_2d.png"],
        test_rows=40,
        seeds=[0, 1],
    )


def _json(d: dict) -> dict:
    return json.loads(json.dumps(d))


def test_each_schema_round_trips_through_json():
    t = _table_one()
    assert TableOne.from_dict(_json(t.to_dict())).to_dict() == _json(t.to_dict())
    old = {k: v for k, v in t.to_dict().items() if k not in ("effect_mae_cm", "per_seed")}
    back = TableOne.from_dict(old)  # a file older than the per-seed reports
    assert back.per_seed is None and "per_seed" not in back.to_dict()
    assert set(back.section()) == {"effect_error_cm", "effect_error_pvalues"}
    v = VariantErrors([3.5, 4.5], {"distinct_z_o": 4}, [_seed(0, 3.5)], [0, 1])
    assert list(v.to_dict()) == ["runs", "symbols", "per_seed", "seeds"]  # written unsorted
    assert VariantErrors.from_dict(_json(v.to_dict())) == v
    c = CnmpResults(0.05, 4.5, 100, "quick")
    assert CnmpResults.from_dict(_json(c.to_dict())) == c
    assert c.section() == {"trajectory_error_rad": 0.05, "physical_effect_error_cm": 4.5}
    ab = BitAblation({4: AblationRow({"cube": 9.0}, 0.7), 5: AblationRow({"cube": 5.0}, 0.6)})
    assert BitAblation.from_dict(_json(ab.to_dict())) == ab
    assert ab.section()["5"] == {"task1_error_cm": {"cube": 5.0}, "plan_time_ms": 0.6}


def test_table_one_section_adds_the_seed_count_and_interval():
    sec = _table_one().section()
    ours = sec["effect_error_cm"]["ours"]
    assert ours["n"] == 2 and ours["ci95"][0] < ours["mean"] < ours["ci95"][1]
    assert effect_problems(sec) == [] and effect_problems(_table_one().to_dict()) == []


def test_the_shipped_stage_files_are_what_their_schema_writes(tmp_path):
    for rel, schema in (("plan/cnmp_results.json", CnmpResults),
                        ("ablation/results.json", BitAblation)):  # fmt: skip
        d = schema.from_dict(json.loads((QUICK / rel).read_text())).to_dict()
        write_json(tmp_path / "f.json", d)
        assert (tmp_path / "f.json").read_bytes() == (QUICK / rel).read_bytes(), rel
    for f in QUICK.glob("train/*/effect_errors.json"):
        v = VariantErrors.from_dict(json.loads(f.read_text()))
        write_json(tmp_path / "f.json", v.to_dict(), indent=None, sort_keys=False)
        assert (tmp_path / "f.json").read_bytes() == f.read_bytes(), f
    train = json.loads((QUICK / "train" / "results.json").read_text())
    assert TableOne.from_dict(train).to_dict() == train


def test_reassembling_the_shipped_quick_run_gives_its_results_and_report(tmp_path):
    from symjax.config import from_dict
    from symjax.stages.report import assemble

    run = tmp_path / "quick"
    shutil.copytree(QUICK, run)
    cfg = from_dict(json.loads((run / "config.json").read_text()))
    res = assemble(cfg, run, device=json.loads((QUICK / "results.json").read_text())["device"])
    assert (run / "results.json").read_bytes() == (QUICK / "results.json").read_bytes()
    # the report's prose may grow between runs; every table row it printed is printed again
    rows = lambda path: [ln for ln in path.read_text().splitlines() if ln.startswith("|")]  # noqa: E731
    assert set(rows(QUICK / "report.md")) <= set(rows(run / "report.md"))
    assert problems(res) == []


def test_check_names_a_bad_table_one_value_in_one_line():
    res = _table_one().section()
    res["per_seed"]["ours"][1]["effect_error_cm"] = "4.5"
    res["per_seed"]["single_stage"][1]["seed"] = 2
    res["per_seed"]["single_stage"][0]["stage1"] = {"codes": {}}
    res["effect_mae_cm"]["ours"]["n"] = 3
    res["effect_error_pvalues"]["single_stage"] = None
    assert effect_problems(res) == [
        "effect_mae_cm.ours.n = 3, but 2 seeds ran",
        "effect_error_pvalues.single_stage = None is no probability",
        "per_seed.ours[1].effect_error_cm = '4.5' is no error in cm",
        "per_seed.single_stage[0].stage1 = {'codes': {}} has no collapsed flag",
        "per_seed.single_stage: seeds [0, 2] differ from ours's [0, 1]",
    ]
    stage_file = _table_one().to_dict()
    stage_file["per_seed"]["ours"].pop()
    assert effect_problems(stage_file) == [
        "per_seed.ours: seeds [0], the file's seeds are [0, 1]",
        "per_seed.ours: 1 seed reports, effect_error_cm.ours 2 runs",
    ]
    assert effect_problems({"per_seed": ["no", "variants"]}) == [
        "per_seed: expected {variant: [seed report]}, got ['no', 'variants']"
    ]


def test_check_names_a_bad_ablation_or_cnmp_value_in_one_line():
    good = BitAblation({4: AblationRow({"cube": 9.0, "ball": 40.0}, 0.7)}).section()
    assert ablation_problems(good) == []
    bad = good | {"5": {"task1_error_cm": {"cube": 600.0}, "plan_time_ms": -1.0}, "x": 3}
    assert ablation_problems(bad) == [
        "bit_ablation.5.plan_time_ms = -1.0 is no time",
        "bit_ablation.5.task1_error_cm.cube = 600.0 outside [0, 500.0]",
        "bit_ablation.5.task1_error_cm: objects ['cube'] differ from bit_ablation.4's "
        "['ball', 'cube']",
        "bit_ablation.x: s_a 'x' is no number of bits",
        "bit_ablation.x: expected {task1_error_cm: {object: cm}, plan_time_ms}, got 3",
    ]
    assert cnmp_problems({"trajectory_error_rad": float("nan")}) == [
        "cnmp.trajectory_error_rad = nan is no error in rad",
        "cnmp.physical_effect_error_cm = None is no error in cm",
    ]
    res = json.loads((QUICK / "results.json").read_text())
    res["cnmp"]["physical_effect_error_cm"] = -2.0
    res["bit_ablation"]["6"]["task1_error_cm"]["cube"] = True
    assert problems(res) == [
        "bit_ablation.6.task1_error_cm.cube = True outside [0, 500.0]",
        "cnmp.physical_effect_error_cm = -2.0 is no error in cm",
    ]


def test_check_loads_no_jax():
    code = "import sys, symjax.stages.check; assert 'jax' not in sys.modules, 'jax loaded'"
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
