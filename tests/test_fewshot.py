"""Few-shot categorisation: effect matching on a case with a known answer, a user object file end
to end, Table III on the debug preset, and the significance tests."""

import numpy as np
import pytest

CAPSULE = """<mujoco model="pill">
  <worldbody>
    <body name="pill">
      <freejoint/>
      <geom type="capsule" size="0.025 0.03" mass="0.12" euler="0 90 0" contype="1"
            conaffinity="3" condim="4" friction="1.0 0.005 0.0001"/>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def trained_setup(debug_run):
    return debug_run


def test_effect_match_recovers_the_symbol_that_generated_the_effects(trained_setup):
    import jax.numpy as jnp

    from symjax.fewshot import effect_match
    from symjax.models.bottleneck import int_to_bits

    cfg, _, ds, agent = trained_setup
    tr = agent.trained
    rows = np.arange(3)
    demos = {k: ds.arrays[k][rows] for k in ("depth", "actions", "effects")}
    _, _, za = tr.predict(demos["depth"], demos["actions"])
    n_o = 2**cfg.model.s_o
    for true_z in (1, n_o - 2):
        zo = jnp.broadcast_to(int_to_bits(jnp.asarray(true_z), cfg.model.s_o), (3, cfg.model.s_o))
        e = np.asarray(tr.model(0).decode(zo, jnp.asarray(za[0])))
        demos["effects"] = e * tr.norm.effect_std + tr.norm.effect_mean
        m = effect_match(tr, demos, range(n_o))
        assert m.symbol == true_z
        assert m.errors[true_z] < 1e-6 < np.delete(m.errors, true_z).min()
        assert m.position_errors_cm[true_z] < 1e-3
    with pytest.raises(ValueError, match="candidate"):
        effect_match(tr, demos, [])


def test_user_object_file_end_to_end(trained_setup, tmp_path, capsys):
    from symjax.cli import main
    from symjax.fewshot import categorise

    cfg, root, ds, agent = trained_setup
    path = tmp_path / "pill.xml"
    path.write_text(CAPSULE)
    res = categorise(cfg, agent, str(path), n_demos=2, backend="cpu")
    seen = res["seen_object_symbols"]
    assert set(seen) == set(ds.objects)
    assert res["effect_symbol"] in seen.values()
    assert res["nearest_seen_by_effect"] in seen and res["nearest_seen_by_visual"] in seen
    assert 0 <= res["visual_symbol"] < 2**cfg.model.s_o
    assert len(res["demo_action_symbols"]) == 2
    assert all(np.isfinite(v) for v in res["replay_error_by_seen_object"].values())
    args = ["fewshot", "--preset", "debug", "--backend", "cpu", "--quiet"]
    args += ["--agent", str(root / "t2" / "agent"), "--out", str(root / "t2"), "--demos", "2"]
    assert main(args + ["--object", str(path), "--plan.support-threshold", "1"]) == 0
    assert "effect symbol" in capsys.readouterr().out
    assert (root / "t2" / "fewshot_pill.json").exists()
    assert main(args + ["--object", "teapot"]) == 2
    assert "unknown object" in capsys.readouterr().err


def test_table3_end_to_end(trained_setup):
    from symjax.stages.table3 import main

    cfg, root, _, agent = trained_setup
    res = main(cfg, agent, root / "t2", backend="cpu")
    for obj in cfg.plan.novel_objects:
        assert set(res["task1_error_cm"][obj]) == {"ours", "visual"}
        for m in ("ours", "visual"):
            assert 0 <= res["task1_error_cm"][obj][m]["mean"] < 200
            assert 0 <= res["task2_success_pct"][obj][m]["mean"] <= 100
        assert 0 <= res["visual_vs_effect_pvalues"]["task1"][obj] <= 1
        f = res["fewshot"][obj]
        assert {"effect_symbol", "visual_symbol", "nearest_seen_by_effect"} <= set(f)
    assert (root / "t2" / "figures" / "visual_vs_effect.png").exists()


def test_significance_tests():
    from symjax.stages.stats import mcnemar_pvalue, paired_t_pvalue

    rng = np.random.default_rng(0)
    a = rng.normal(5, 1, 100)
    assert paired_t_pvalue(a, a) == 1.0
    assert paired_t_pvalue(a, a + 1.0 + rng.normal(0, 0.1, 100)) < 1e-6
    assert paired_t_pvalue(a, a + rng.normal(0, 1, 100)) > 1e-3
    s = rng.random(100) < 0.5
    assert mcnemar_pvalue(s, s) == 1.0
    better = s | (rng.random(100) < 0.6)
    assert mcnemar_pvalue(better, s) < 1e-3
    # exact: 1 discordant pair of 1 -> p = 1; 10 of 10 one way -> 2 * 0.5**10
    assert mcnemar_pvalue([True], [False]) == 1.0
    assert mcnemar_pvalue([True] * 10, [False] * 10) == pytest.approx(2 * 0.5**10)
    with pytest.raises(ValueError, match="matched"):
        paired_t_pvalue([1, 2], [1, 2, 3])


def test_demonstrations_take_the_primitives_in_turn(debug_cfg):
    """Three demonstrations meet push, pick-X and pick-Y; with cover off they are drawn as in
    exploration (the same rows a training collection would give for those seeds)."""
    import dataclasses

    from symjax.fewshot import demo_primitives, demonstrations

    cfg = dataclasses.replace(
        debug_cfg, collect=dataclasses.replace(debug_cfg.collect, backend="cpu")
    )
    demos = demonstrations(cfg, "cube", 3, backend="cpu")
    assert demos["primitive"].tolist() == [0, 1, 2]
    assert (
        demo_primitives(5, True).tolist() == [0, 1, 2, 0, 1] and demo_primitives(5, False) is None
    )
    drawn = dataclasses.replace(cfg, plan=dataclasses.replace(cfg.plan, fewshot_cover=False))
    random = demonstrations(drawn, "cube", 3, backend="cpu")
    assert random["primitive"].shape == (3,)
    # the forced primitive changes the primitive only: same placement from the same seed
    np.testing.assert_array_equal(random["init_pos"], demos["init_pos"])


def test_modality_mse_weighs_motion_force_and_contact_equally():
    from symjax.fewshot import modality_mse

    diff = np.zeros((2, 1, 4, 7))
    diff[0, ..., 6] = 1.0  # contact, one channel of seven
    diff[1, ..., 0:3] = 1.0  # all three position channels
    np.testing.assert_allclose(modality_mse(diff), [1 / 3, 1 / 3])
