"""Table II and CNMP experiments and `symjax plan`, end to end on the debug preset (cpu backend)."""

import numpy as np
import pytest


@pytest.fixture(scope="module")
def setup(debug_run):
    return debug_run


def test_table2_end_to_end(setup):
    from symjax.stages.table2 import main

    cfg, root, _, agent = setup
    res = main(cfg, agent, root / "t2", backend="cpu")
    for obj in cfg.plan.task_objects:
        e = res["task1_error_cm"][obj]["ours"]
        s = res["task2_success_pct"][obj]["ours"]
        assert 0 <= e["mean"] < 200 and len(e["runs"]) == cfg.plan.runs
        assert 0 <= s["mean"] <= 100
    assert (root / "t2" / "results.json").exists()


def test_cnmp_stage_builds_an_agent_that_loads_as_it_was(setup):
    from symjax.act.agent import load_agent
    from symjax.stages.cnmp import main

    cfg, root, ds, agent = setup
    res, built = main(cfg, ds, agent.trained, root / "cnmp", backend="cpu", progress=False)
    assert 0 < res["trajectory_error_rad"] < 10
    assert 0 <= res["physical_effect_error_cm"] < 200
    loaded = load_agent(root / "cnmp" / "agent", cfg)
    np.testing.assert_array_equal(loaded.library.E, built.library.E)
    assert loaded.seen_symbols == built.seen_symbols and set(loaded.seen_symbols) == set(ds.objects)
    d, a = ds.arrays["depth"][:3], ds.arrays["actions"][:3]
    np.testing.assert_allclose(
        loaded.trained.predict(d, a)[0][0], built.trained.predict(d, a)[0][0]
    )
    traj = built.controller.trajectory(0, np.array([1, 2]), ds.arrays["init_pos"][:2], a[0, 0])
    np.testing.assert_allclose(
        loaded.controller.trajectory(0, np.array([1, 2]), ds.arrays["init_pos"][:2], a[0, 0]), traj
    )


def test_an_agent_of_another_config_or_a_missing_one_is_refused(setup, tmp_path):
    import dataclasses

    from symjax.act.agent import AgentError, load_agent

    cfg, root, _, _ = setup
    other = dataclasses.replace(cfg, model=dataclasses.replace(cfg.model, s_a=4))
    with pytest.raises(AgentError, match="model.s_a"):
        load_agent(root / "t2" / "agent", other)
    with pytest.raises(AgentError, match="no agent"):
        load_agent(tmp_path, cfg)


def test_cli_plan(setup, capsys):
    from symjax.cli import main

    cfg, root, _, _ = setup
    args = [
        "plan",
        "--preset",
        "debug",
        "--backend",
        "cpu",
        "--quiet",
        "--agent",
        str(root / "t2" / "agent"),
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

    cfg, root, ds, _ = setup
    res = main(cfg, ds, root / "abl", backend="cpu", bits=(4, 5), progress=False)
    assert set(res["bit_ablation"]) == {"4", "5"}
    for r in res["bit_ablation"].values():
        assert r["plan_time_ms"] > 0 and set(r["task1_error_cm"]) == set(cfg.plan.task_objects)
    assert (root / "abl" / "bit_ablation.png").exists()


def test_the_agent_is_the_seed_of_lowest_validation_loss(setup, tmp_path):
    import dataclasses
    import json

    from symjax.act.agent import build_agent, load_agent, select_seed
    from symjax.train.loop import train_variant

    cfg, _, ds, _ = setup
    trained = train_variant(cfg, ds, "ours", tmp_path / "ours", seeds=(0, 1), progress=False)
    assert trained.best_val.shape == (2,) and np.isfinite(trained.best_val).all()
    k = int(np.argmin(trained.best_val))
    swapped = dataclasses.replace(trained, best_val=trained.best_val[::-1].copy())
    assert select_seed(trained) == k and select_seed(swapped) == 1 - k
    from symjax.train.inference import object_symbol

    # the seed that is not the first: a consumer reading seed 0 would read another network
    agent = build_agent(cfg, ds, swapped, tmp_path / "agent", progress=False)
    assert agent.trained.seeds == (1 - k,) and agent.seed_index == 0
    loaded = load_agent(tmp_path / "agent", cfg)
    for obj in cfg.plan.task_objects:  # the built agent plans with the symbols the loaded one has
        assert object_symbol(agent.trained, obj, cfg) == object_symbol(loaded.trained, obj, cfg)
    d, a = ds.arrays["depth"][:3], ds.arrays["actions"][:3]
    for x, y in zip(agent.trained.predict(d, a), trained.predict(d, a), strict=True):
        np.testing.assert_array_equal(x[0], y[1 - k])
    agent = build_agent(cfg, ds, trained, tmp_path / "agent", progress=False)
    assert agent.trained.seeds == (k,)
    meta = json.loads((tmp_path / "agent" / "agent.json").read_text())
    assert meta["seed"] == k
    assert meta["seed_val_losses"] == {str(s): float(v) for s, v in enumerate(trained.best_val)}
    d, a = ds.arrays["depth"][:3], ds.arrays["actions"][:3]
    np.testing.assert_allclose(
        load_agent(tmp_path / "agent", cfg).trained.predict(d, a)[0][0],
        trained.predict(d, a)[0][k],
        rtol=1e-5,
        atol=1e-6,
    )
