"""Imagined CNMP demonstrations: the action encoder alone gives the symbols `predict` gives; the
imagined rows are exploration trajectories of their own seeds, labelled with the object's symbol;
build_agent trains the CNMP on them beside the recorded rows."""

import dataclasses

import numpy as np


def test_action_symbols_equal_predicts(debug_run):
    _, _, ds, agent = debug_run
    tr = agent.trained
    rows = np.arange(min(ds.n, 40))
    _, _, za = tr.predict(ds.arrays["depth"][rows], ds.arrays["actions"][rows])
    from symjax.models.bottleneck import bits_to_int

    want = np.asarray(bits_to_int(za[agent.seed_index]))
    got = tr.action_symbols(ds.arrays["actions"][rows], agent.seed_index, chunk=16)  # 3 chunks
    np.testing.assert_array_equal(got, want)


def test_imagined_rows_are_new_exploration_trajectories_with_the_objects_symbol(debug_run):
    from symjax.train.imagined import imagined

    cfg, _, ds, agent = debug_run
    seen = agent.seen_symbols
    out = imagined(cfg, agent.trained, ds.objects, seen, 6, agent.seed_index)
    n = 6 * len(seen)
    assert out["actions"].shape == (n, cfg.sim.T, 7) and out["init_pos"].shape == (n, 3)
    np.testing.assert_array_equal(out["z_o"], np.repeat(list(seen.values()), 6))
    np.testing.assert_array_equal(
        out["z_a"], agent.trained.action_symbols(out["actions"], agent.seed_index)
    )
    (x0, x1), (y0, y1) = cfg.sim.workspace_x, cfg.sim.workspace_y
    p = out["init_pos"]
    assert np.all((p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1))
    # never a recorded interaction: every imagined trajectory differs from every recorded one
    gap = np.abs(out["actions"][:, None] - ds.arrays["actions"][None]).max(axis=(2, 3))
    assert gap.min() > 1e-3
    again = imagined(cfg, agent.trained, ds.objects, seen, 6, agent.seed_index)
    np.testing.assert_array_equal(again["actions"], out["actions"])  # seeded


def test_build_agent_trains_the_cnmp_on_recorded_and_imagined_rows(debug_run, tmp_path,
                                                                   monkeypatch):  # fmt: skip
    import symjax.act.agent as agent_mod
    from symjax.train.loop import train_variant

    cfg, root, ds, _ = debug_run
    cfg = dataclasses.replace(cfg, cnmp=dataclasses.replace(cfg.cnmp, imagined=4, epochs=1))
    trained = train_variant(cfg, ds, "ours", root / "t2" / "ours", seeds=cfg.train.seeds[:1],
                            progress=False, load_only=True)  # fmt: skip
    seen_shapes = []
    real = agent_mod.train_cnmp

    def spy(cfg_, actions, gammas, out, **kw):
        seen_shapes.append((actions.shape, gammas.shape))
        return real(cfg_, actions, gammas, out, **kw)

    monkeypatch.setattr(agent_mod, "train_cnmp", spy)
    agent_mod.build_agent(cfg, ds, trained, tmp_path / "agent", progress=False)
    n = len(trained.splits.train) + 4 * len(ds.objects)
    ((a, g),) = seen_shapes
    assert a == (n, cfg.sim.T, 7) and g[0] == n


def test_a_negative_imagined_count_is_refused(debug_cfg):
    import pytest

    from symjax.validate import ConfigError, check_values

    cfg = dataclasses.replace(debug_cfg, cnmp=dataclasses.replace(debug_cfg.cnmp, imagined=-1))
    with pytest.raises(ConfigError, match=r"cnmp.imagined must be >= 0, got -1"):
        check_values(cfg)
