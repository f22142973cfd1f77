"""Table II and CNMP experiments and `symjax plan`, end to end on the debug preset (cpu backend)."""

import pytest


@pytest.fixture(scope="module")
def setup(debug_run):
    cfg, root, _, _ = debug_run
    return cfg, root


def test_table2_end_to_end(setup):
    from symjax.stages.table2 import main

    cfg, root = setup
    res = main(cfg, root / "ds", root / "t2", backend="cpu", progress=False)
    for obj in cfg.plan.task_objects:
        e = res["task1_error_cm"][obj]["ours"]
        s = res["task2_success_pct"][obj]["ours"]
        assert 0 <= e["mean"] < 200 and len(e["runs"]) == cfg.plan.runs
        assert 0 <= s["mean"] <= 100
    assert (root / "t2" / "agent" / "library.npz").exists()


def test_cnmp_experiment(setup):
    from symjax.stages.cnmp import main

    cfg, root = setup
    res = main(cfg, root / "ds", root / "t2", backend="cpu", progress=False)  # reuses the agent
    assert 0 < res["trajectory_error_rad"] < 10
    assert 0 <= res["physical_effect_error_cm"] < 200


def test_cli_plan(setup, capsys):
    from symjax.cli import main

    cfg, root = setup
    args = [
        "plan",
        "--preset",
        "debug",
        "--backend",
        "cpu",
        "--quiet",
        "--data",
        str(root / "ds"),
        "--out",
        str(root / "t2"),
        "--plan.support-threshold",
        "1",
    ]
    assert main(args + ["--task", "1", "--object", "cube"]) == 0
    out = capsys.readouterr().out
    assert "predicted" in out and "error" in out and "z_o=" in out
    assert main(args + ["--object", "teapot"]) == 2
    assert "unknown object" in capsys.readouterr().err


@pytest.mark.slow  # ~25 s: trains two more agents; table2 covers the same machinery
def test_bit_ablation_end_to_end(setup):
    from symjax.stages.ablation import main

    cfg, root = setup
    res = main(cfg, root / "ds", root / "abl", backend="cpu", bits=(4, 5), progress=False)
    assert set(res["bit_ablation"]) == {"4", "5"}
    for r in res["bit_ablation"].values():
        assert r["plan_time_ms"] > 0 and set(r["task1_error_cm"]) == set(cfg.plan.task_objects)
    assert (root / "abl" / "bit_ablation.png").exists()
