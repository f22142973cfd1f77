"""`symjax reproduce`: stage bookkeeping and resumption, config refusal, the results checker and
the report (the full debug run is CI's separate step, see .ci/run)."""

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest


def symjax_cli(*args: str, timeout: int = 300, cwd=None) -> subprocess.CompletedProcess:
    """The installed `symjax` console script (beside this interpreter), as a user runs it."""
    exe = Path(sys.executable).with_name("symjax")
    assert exe.exists(), f"no console script at {exe}: install the project (pip install -e .)"
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    return subprocess.run(
        [str(exe), *args], capture_output=True, text=True, timeout=timeout, env=env, cwd=cwd
    )


@pytest.mark.slow  # ~50 s: two debug reproductions (test_stages_resume_... keeps the logic)
def test_console_script_resumes_the_same_command_and_refuses_another_config(tmp_path):
    out = str(tmp_path / "run")
    first = symjax_cli("reproduce", "--preset", "debug", "--out", out, "--stages",
                       "collect", "train", "--quiet")  # fmt: skip
    assert first.returncode == 0, first.stderr
    cfg = json.loads((tmp_path / "run" / "config.json").read_text())
    assert cfg["collect"]["backend"] == "cpu"  # resolved, as the stages ran
    done = json.loads((tmp_path / "run" / "stages.json").read_text())
    # the same command again, the backend spelled out this time: nothing is recomputed
    again = symjax_cli("reproduce", "--preset", "debug", "--out", out, "--stages",
                       "collect", "train", "--backend", "cpu", "--quiet")  # fmt: skip
    assert again.returncode == 0, again.stderr
    assert "collect: done earlier" in again.stdout and "train: done earlier" in again.stdout
    assert json.loads((tmp_path / "run" / "stages.json").read_text()) == done
    assert json.loads((tmp_path / "run" / "config.json").read_text()) == cfg
    # a later stage into the same folder runs (it is the same run)
    assert json.loads((tmp_path / "run" / "results.json").read_text())["effect_error_cm"]
    # another config: one line naming the field, exit 2, the run's files untouched
    other = symjax_cli("reproduce", "--preset", "debug", "--out", out, "--stages", "collect",
                       "--train.lr", "0.5", "--quiet")  # fmt: skip
    assert other.returncode == 2
    assert "train.lr" in other.stderr and "Traceback" not in other.stderr
    assert len(other.stderr.strip().splitlines()) == 1
    assert json.loads((tmp_path / "run" / "config.json").read_text()) == cfg


def test_stages_resume_and_refuse_other_configs(debug_cfg, tmp_path, capsys):
    from symjax.stages.reproduce import StageError, reproduce

    cfg = dataclasses.replace(
        debug_cfg, collect=dataclasses.replace(debug_cfg.collect, backend="cpu")
    )
    res = reproduce(cfg, tmp_path, "cpu", stages=["collect"], progress=False)
    state = json.loads((tmp_path / "stages.json").read_text())
    assert state["collect"]["done"] and state["collect"]["seconds"] > 0
    assert res["timing_s"]["collect"] == pytest.approx(state["collect"]["seconds"])
    assert (tmp_path / "data" / "manifest.json").exists() and (tmp_path / "report.md").exists()
    capsys.readouterr()
    reproduce(cfg, tmp_path, "cpu", stages=["collect"], progress=False)
    assert "collect: done earlier" in capsys.readouterr().out
    other = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, lr=0.5))
    with pytest.raises(StageError, match="train.lr = 0.0001, this call asks for 0.5"):
        reproduce(other, tmp_path, "cpu", stages=["collect"], progress=False)
    with pytest.raises(StageError, match="unknown stage"):
        reproduce(cfg, tmp_path, "cpu", stages=["colect"], progress=False)


def test_a_run_made_with_other_mjcf_files_or_tool_paths_is_refused(debug_cfg, tmp_path):
    from symjax.stages.reproduce import WORLD, StageError, reproduce, world_identity

    cfg = dataclasses.replace(
        debug_cfg, collect=dataclasses.replace(debug_cfg.collect, backend="cpu")
    )
    reproduce(cfg, tmp_path, "cpu", stages=["collect"], progress=False)
    world = json.loads((tmp_path / WORLD).read_text())
    assert world == world_identity(cfg)
    seen, novel = cfg.collect.objects[0], cfg.plan.novel_objects[0]
    assert {f"object:{seen}", f"object:{novel}", "object:target", "scene.xml"} <= set(
        world["files"]
    )
    # what an edited object file leaves behind: the run's record of it no longer matches
    edited = {**world, "files": {**world["files"], f"object:{seen}": "0" * 64}}
    (tmp_path / WORLD).write_text(json.dumps(edited))
    with pytest.raises(StageError, match=rf"other MJCF files \(object:{seen}\)"):
        reproduce(cfg, tmp_path, "cpu", stages=["collect"], progress=False)
    (tmp_path / WORLD).write_text(json.dumps({**world, "primitives": -1}))
    with pytest.raises(StageError, match="other tool paths"):
        reproduce(cfg, tmp_path, "cpu", stages=["collect"], progress=False)
    # finished stages without the record (a folder older than it): nothing to compare with
    (tmp_path / WORLD).unlink()
    with pytest.raises(StageError, match="before symjax recorded the MJCF files"):
        reproduce(cfg, tmp_path, "cpu", stages=["collect"], progress=False)
    assert not (tmp_path / WORLD).exists()


def _results():
    s = {"mean": 4.0, "std": 0.7071067811865476, "runs": [3.5, 4.5]}
    return {
        "schema_version": 1,
        "preset": "debug",
        "backend": "cpu",
        "device": "cpu",
        "effect_error_cm": {"ours": s, "single_stage": s},
        "effect_error_pvalues": {"single_stage": 0.3},
        "task1_error_cm": {
            "cube": {"ours": s, "diffusion_policy": s},
            "torus": {"ours": s, "visual": s},
        },
        "task2_success_pct": {"cube": {"ours": {"mean": 50.0, "std": 0.0, "runs": [50.0]}}},
        "task_pvalues": {"task1": {"cube": 0.01}},
        "bit_ablation": {"5": {"task1_error_cm": {"cube": 4.0}, "plan_time_ms": 3.0}},
        "fewshot": {
            "torus": {
                "effect_symbol": 1,
                "visual_symbol": 2,
                "nearest_seen_by_effect": "cube",
                "nearest_seen_by_visual": "ball",
            }
        },
        "planner": {"median_ms": 2.0, "p95_ms": 9.0, "expansions_median": 12.0},
        "timing_s": {"collect": 3.0, "total": 3.0},
    }


def test_results_checker_accepts_the_schema_and_names_each_problem():
    from symjax.stages.check import problems

    good = _results()
    assert problems(good) == []
    bad = _results()
    del bad["fewshot"]
    bad["task2_success_pct"]["cube"]["ours"]["mean"] = 140.0
    bad["effect_error_pvalues"]["single_stage"] = 1.5
    bad["planner"]["p95_ms"] = 1.0
    bad["task1_error_cm"]["cube"]["dp"] = bad["task1_error_cm"]["cube"].pop("diffusion_policy")
    found = "\n".join(problems(bad))
    for needle in ("'fewshot'", "140.0", "single_stage = 1.5", "planner", "unknown method 'dp'"):
        assert needle in found


def test_report_shows_paper_numbers_beside_ours():
    from symjax.stages.report import render_report

    md = render_report(_results(), None, None, {"fewshot": {"torus": {}}})
    assert "| ours | 1.70 ± 0.036 | 4.00 ± 0.71 (2 seeds) |" in md
    # Table II: one row per method, the paper's value beside each (cube: ours 4.49, DP 5.09)
    assert "| cube | ours | 4.00, sd 0.71 over 2 runs | 4.49 |" in md
    assert "| Diffusion Policy (image) | 4.00, sd 0.71 over 2 runs | 5.09 | 0.01 |" in md
    assert "torus" in md and "cube / ball" in md  # few-shot vs the paper's assignment


def test_help_names_the_stages_and_the_config_overrides():
    from symjax.stages.reproduce import STAGES

    res = symjax_cli("reproduce", "--help")
    assert res.returncode == 0, res.stderr
    text = " ".join(res.stdout.split())
    assert f"stages, in order: {', '.join(STAGES)}" in text
    for flag in ("--train.lr", "--sim.workspace-x", "--plan.tests-per-object", "--dp.horizon"):
        assert flag in text.split(), flag
    collect = symjax_cli("collect", "--help")
    assert "--collect.per-object" in collect.stdout and "mujoco.rollout" in collect.stdout
