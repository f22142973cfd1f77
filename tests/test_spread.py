"""Few-shot matching by likelihood: the residual spread, a broad symbol that loses by it, the
margin, and agent folders with and without a spread."""

import dataclasses

import numpy as np
import pytest


def _rows(value: float, noise: float, n: int, T: int = 4) -> np.ndarray:
    """n residual rows [n, T, 7] alternating value +- noise (mean value, spread noise)."""
    sign = np.where(np.arange(n) % 2, 1.0, -1.0)[:, None, None]
    return np.broadcast_to(value + sign * noise, (n, T, 7)).copy()


def test_residual_spread_pools_time_and_shrinks_thin_cells():
    from symjax.spread import residual_spread

    resid = np.concatenate([_rows(0, 1.0, 40), _rows(0, 0.3, 40), _rows(0, 0.3, 1)])
    zo = np.r_[np.zeros(40, int), np.ones(40, int), [2]]
    za = np.zeros(81, int)
    var = residual_spread(resid, zo, za, 4, 2, prior_rows=5, floor=0.01)
    assert var.shape == (4, 2, 7)
    total = 40 * 1.0 + 41 * 0.09  # every row's mean square, pooled over time
    per_a = (total + 5 * total / 81) / 86  # shrunk toward the global mean square
    np.testing.assert_allclose(var[0, 0], (40 + 5 * per_a) / 45, rtol=1e-5)
    np.testing.assert_allclose(var[1, 0], (40 * 0.09 + 5 * per_a) / 45, rtol=1e-5)
    assert var[2, 0, 0] > 2 * var[1, 0, 0]  # one row: mostly its prior, not its own 0.09
    np.testing.assert_allclose(var[3, 0], per_a, rtol=1e-5)  # no row: the z_a prior
    assert (var[:, 1] > 0.01).all()  # an unused action symbol: the global variance
    assert residual_spread(np.zeros((3, 4, 7)), [0, 0, 1], [0, 1, 1], 2, 2).min() == 0.01


def test_broad_symbol_wins_by_mse_and_loses_by_likelihood():
    """Symbol 0 covers two behaviours (residuals +-1 around its mean 0), symbol 1 one (+-0.3 around
    its mean 0.5). Demonstrations at 0.2 lie nearer the broad mean, and one narrow spread from the
    tight one: the MSE takes the broad symbol, the likelihood the tight."""
    from symjax.fewshot import Match, rule_scores
    from symjax.spread import residual_spread

    resid = np.concatenate([_rows(0, 1.0, 40), _rows(0, 0.3, 40)])
    zo, za = np.r_[np.zeros(40, int), np.ones(40, int)], np.zeros(80, int)
    spread = residual_spread(resid, zo, za, 2, 1)
    assert spread[0].min() > 5 * spread[1].max()
    cands, z_a = np.array([0, 1]), np.zeros(3, int)
    rng = np.random.default_rng(0)
    demo = 0.2 + 0.02 * rng.normal(size=(3, 4, 7))
    diff = np.stack([0.0 - demo, 0.5 - demo])  # [K, n, T, 7] predicted - recorded
    matches = {}
    for var in (None, spread[cands[:, None], z_a[None]]):
        rule, scores = rule_scores(diff, var)
        matches[rule] = Match(cands, scores, scores.mean(1), np.zeros(2), z_a, rule)
    assert matches["mse"].symbol == 0 and matches["nll"].symbol == 1
    for m in matches.values():
        margin, noise = m.margin
        assert m.runner_up == 1 - m.symbol and margin > 0 and not m.ambiguous
        np.testing.assert_allclose(margin, np.diff(np.sort(m.score))[0], rtol=1e-6)
        assert 0 < noise < margin


def test_margin_within_noise_is_flagged():
    from symjax.fewshot import Match

    z = np.zeros(3, int)
    # demo 1 and 2 favour symbol 0 a little, demo 3 symbol 1 a lot: margin 0.1 +- 0.7
    scores = np.array([[1.0, 1.0, 2.2], [1.5, 1.5, 1.0]])
    m = Match(np.array([0, 1]), scores, scores.mean(1), np.zeros(2), z, "nll")
    margin, noise = m.margin
    assert m.symbol == 1 and m.runner_up == 0
    np.testing.assert_allclose(margin, 0.0 + (0.5 + 0.5 - 1.2) / -3)
    np.testing.assert_allclose(noise, np.std([-0.5, -0.5, 1.2], ddof=1) / np.sqrt(3))
    assert m.ambiguous
    one = Match(np.array([4]), scores[:1], scores[:1].mean(1), np.zeros(1), z, "nll")
    assert one.margin == (float("inf"), 0.0) and one.runner_up is None and not one.ambiguous
    single = Match(np.array([0, 1]), scores[:, :1], scores[:, 0], np.zeros(2), z[:1], "nll")
    assert single.margin[1] == float("inf") and single.ambiguous  # one demonstration: unknown


@pytest.fixture(scope="module")
def saved(tmp_path_factory, debug_cfg):
    """(cfg, folder): a debug agent with deterministic weights and no spread (an older folder)."""
    from agent_folder import random_agent

    cfg = dataclasses.replace(
        debug_cfg, collect=dataclasses.replace(debug_cfg.collect, backend="cpu")
    )
    return cfg, random_agent(cfg, tmp_path_factory.mktemp("agent") / "agent")


def _demos(cfg, n: int = 3) -> dict:
    from symjax.sim.scene import HOME_CTRL

    rng = np.random.default_rng(1)
    size, T = cfg.sim.depth_size, cfg.sim.T
    return {
        "depth": np.full((n, size, size), 0.5, np.float32),
        "actions": (HOME_CTRL + 0.05 * rng.normal(size=(n, T, 7))).astype(np.float32),
        "effects": (0.05 * rng.normal(size=(n, T, 7))).astype(np.float32),
    }


def test_old_folder_without_spread_loads_and_matches_by_mse(saved):
    from symjax.act.agent import SPREAD_FILE, load_agent
    from symjax.fewshot import effect_match

    cfg, path = saved
    assert not (path / SPREAD_FILE).exists()
    agent = load_agent(path, cfg)
    assert agent.spread is None
    m = effect_match(agent.trained, _demos(cfg), [0, 1, 2])
    assert m.rule == "mse" and m.symbol in (0, 1, 2)
    np.testing.assert_allclose(m.score, m.errors, rtol=1e-6)  # the rule before: the MSE
    assert np.isfinite(m.margin).all()


def test_spread_round_trips_through_the_agent_folder(saved, tmp_path):
    from symjax.act.agent import SPREAD_FILE, AgentError, load_agent, save_agent
    from symjax.fewshot import effect_match

    cfg, path = saved
    agent = load_agent(path, cfg)
    n_o, n_a = agent.library.support.shape
    spread = np.random.default_rng(2).uniform(0.05, 2.0, (n_o, n_a, 7)).astype(np.float32)
    out = save_agent(dataclasses.replace(agent, spread=spread), cfg, tmp_path / "agent")
    back = load_agent(out, cfg)
    np.testing.assert_array_equal(back.spread, spread)
    # the library plans with it in metres (plan.risk_weight); without a spread it has none
    from symjax.library import spread_distance

    want = spread_distance(spread, back.trained.norm.effect_std)
    np.testing.assert_array_equal(back.library.spread, want)
    assert agent.library.spread is None and agent.library.penalty(0, 1.0) == ()
    assert back.library.penalty(0, 2.0) == pytest.approx(tuple(2.0 * want[0]))
    demos = _demos(cfg)
    m = effect_match(back.trained, demos, [0, 1, 2], spread=back.spread)
    old = effect_match(back.trained, demos, [0, 1, 2])
    assert m.rule == "nll" and np.isfinite(m.score).all()
    np.testing.assert_allclose(m.errors, old.errors, rtol=1e-6)  # the MSE is still reported
    # saved again without a spread: the file goes, not left to the next agent
    save_agent(back.__class__(**{**vars(back), "spread": None}), cfg, out)
    assert not (out / SPREAD_FILE).exists()
    from symjax.act.agent_meta import read_agent_meta, seal
    from symjax.io import write_json
    from symjax.spread import save_spread

    def recorded():  # agent.json records the file as its writer would: the loader's checks run
        write_json(out / "agent.json", seal(read_agent_meta(out), out))

    save_spread(out / SPREAD_FILE, spread)
    with pytest.raises(AgentError, match=f"{SPREAD_FILE} is not recorded"):  # not this agent's
        load_agent(out, cfg)
    for bad in (spread[:1], -spread):
        save_spread(out / SPREAD_FILE, bad)
        recorded()
        with pytest.raises(AgentError, match="spread"):
            load_agent(out, cfg)
    (out / SPREAD_FILE).write_bytes(b"not a zip")
    recorded()
    with pytest.raises(AgentError, match="corrupt"):
        load_agent(out, cfg)
