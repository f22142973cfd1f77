"""CNMP controller: masking invariance, NLL descent, conditioning on gamma, resume, shapes."""

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from flax import nnx

from symjax.models.cnmp import CNMP, gammas_from_symbols, generate
from symjax.train.cnmp_loop import train_cnmp, trajectory_error_rad
from symjax.train.cnmp_step import make_step_fn, sample_batch
from symjax.train.inference import TrajNorm
from symjax.train.losses import gaussian_nll
from symjax.train.shell import TrainingError

G = 5 + 3 + 3  # debug / paper s_a = 5, s_o = 3, p_0


def _sines(n: int, T: int, sign: float = 1.0, seed: int = 0) -> np.ndarray:
    """[n, T, 7] synthetic demonstrations: a shared start pose plus sign * a * sin(pi t) per joint,
    the amplitude a in [0.4, 0.6] varying by demonstration."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, T)[None, :, None]
    amp = rng.uniform(0.4, 0.6, (n, 1, 1))
    start = np.array([0.0, -1.2, 1.0, -1.4, -1.6, 0.3, 0.04])
    shape = np.array([1.0, 0.5, -0.8, 0.6, 1.2, -1.0, 0.02])
    return (start + sign * amp * np.sin(np.pi * t) * shape).astype(np.float32)


def _gammas(n: int, z_a: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    za = np.zeros((n, 5), np.float32)
    za[:, -1] = z_a
    zo = np.tile(np.array([[1.0, 0.0, 1.0]], np.float32), (n, 1))
    p0 = rng.uniform([0.5, -0.2, 0.02], [0.8, 0.2, 0.02], (n, 3)).astype(np.float32)
    return np.asarray(gammas_from_symbols(zo, za, p0))


@pytest.fixture(scope="module")
def cnmp(debug_cfg):
    return CNMP(G, debug_cfg.cnmp, nnx.Rngs(0))


def test_gammas_are_ordered_action_object_position():
    from symjax.models.cnmp import P0_CENTRE, P0_SCALE

    g = gammas_from_symbols(np.ones((2, 3)), np.zeros((2, 5)), np.full((2, 3), 0.5))
    p0 = (0.5 - np.array(P0_CENTRE)) / P0_SCALE
    np.testing.assert_allclose(g[0], [0] * 5 + [1] * 3 + list(p0), rtol=1e-6)


def test_masked_padding_leaves_the_output_unchanged(cnmp, debug_cfg):
    key = jax.random.key(0)
    obs = jax.random.normal(key, (3, 2, 1 + 7 + G))
    t = jnp.linspace(0, 1, 6)[None, :, None].repeat(3, 0)
    mean, std = cnmp(obs, jnp.ones((3, 2)), t)
    garbage = 1e3 * jax.random.normal(jax.random.key(1), (3, 4, 1 + 7 + G))
    padded = jnp.concatenate([obs[:, :1], garbage[:, :2], obs[:, 1:], garbage[:, 2:]], axis=1)
    mask = jnp.array([1.0, 0.0, 0.0, 1.0, 0.0, 0.0])
    mean2, std2 = cnmp(padded, jnp.broadcast_to(mask, (3, 6)), t)
    np.testing.assert_allclose(mean2, mean, atol=1e-6)
    np.testing.assert_allclose(std2, std, atol=1e-6)
    assert mean.shape == std.shape == (3, 6, 7)
    assert float(std.min()) > debug_cfg.cnmp.min_std


def test_gaussian_nll_matches_the_closed_form_and_masks():
    mean, std, x = jnp.zeros((1, 2, 7)), jnp.full((1, 2, 7), 2.0), jnp.ones((1, 2, 7))
    want = 7 * (0.5 * 0.25 + np.log(2.0) + 0.5 * np.log(2 * np.pi))
    np.testing.assert_allclose(gaussian_nll(mean, std, x), want, rtol=1e-6)
    x_bad = x.at[0, 1].set(jnp.inf)
    np.testing.assert_allclose(
        gaussian_nll(mean, std, x_bad, jnp.array([[1.0, 0.0]])), want, rtol=1e-6
    )


def test_sample_batch_shapes_and_masks(debug_cfg):
    c, T = dataclasses.replace(debug_cfg.cnmp, max_context=5), 20
    trajs = jnp.asarray(_sines(6, T))
    b = sample_batch(
        jax.random.key(0),
        trajs,
        jnp.asarray(_gammas(6, 0)),
        jnp.arange(4),
        c.max_context,
        c.n_targets,
    )
    assert b["obs"].shape == (4, c.max_context, 1 + 7 + G) and b["obs_mask"].shape == (4, 5)
    assert b["t_target"].shape == (4, c.n_targets, 1) and b["target"].shape == (4, c.n_targets, 7)
    n_obs = np.asarray(b["obs_mask"]).sum(1)
    assert np.all((1 <= n_obs) & (n_obs <= c.max_context))
    assert np.all(np.asarray(b["obs_mask"])[:, 0] == 1)  # the observed points come first
    assert np.all(np.asarray(b["obs"])[:, 0, 0] == 0)  # and the first is the start, t = 0
    # the observed joint angles are the trajectory at the observed times
    k = np.rint(np.asarray(b["obs"][..., 0]) * (T - 1)).astype(int)
    np.testing.assert_allclose(b["obs"][..., 1:8], np.asarray(trajs)[np.arange(4)[:, None], k])


def test_jitted_train_step_lowers_the_nll_on_a_fixed_batch(debug_cfg):
    c = debug_cfg.cnmp
    trajs = TrajNorm.fit(_sines(16, 20)).standardise(_sines(16, 20))
    data = {"trajs": jnp.asarray(trajs), "gammas": jnp.asarray(_gammas(16, 0))}
    graphdef, params, rest = nnx.split(CNMP(G, c, nnx.Rngs(0)), nnx.Param, ...)
    tx = optax.adam(1e-2)
    opt_state = tx.init(params)
    step = jax.jit(make_step_fn(graphdef, tx, c.max_context, c.n_targets), donate_argnums=(0, 1))
    idx, key = jnp.arange(16), jax.random.key(3)  # same key: the same contexts and targets
    losses = []
    for _ in range(100):
        params, opt_state, loss = step(params, opt_state, rest, data, idx, key)
        losses.append(float(loss))
    assert np.isfinite(losses).all() and losses[-1] < losses[0] - 1.0


def test_generate_shapes_single_and_batched(cnmp):
    mean, std = generate(cnmp, jnp.zeros(G), jnp.zeros(7), 13)
    assert mean.shape == std.shape == (13, 7)
    mean, std = generate(cnmp, jnp.zeros((4, G)), jnp.zeros(7), 13)
    assert mean.shape == std.shape == (4, 13, 7)
    mean, _ = generate(cnmp, jnp.zeros((2, 3, G)), jnp.zeros((3, 7)), 5)
    assert mean.shape == (2, 3, 5, 7)


def _cfg(debug_cfg, **cnmp):
    return dataclasses.replace(debug_cfg, cnmp=dataclasses.replace(debug_cfg.cnmp, **cnmp))


def test_generate_reproduces_each_family_from_gamma_alone(debug_cfg, tmp_path):
    """Two families with the same start pose, told apart only by one action bit of gamma."""
    T, n = debug_cfg.sim.T, 16
    up, down = _sines(n, T, 1.0, seed=0), _sines(n, T, -1.0, seed=1)
    actions = np.concatenate([up, down])
    gammas = np.concatenate([_gammas(n, 0, seed=2), _gammas(n, 1, seed=3)])
    cfg = _cfg(
        debug_cfg,
        encoder_hidden=(64, 64),
        decoder_hidden=(64, 64),
        lr=3e-3,
        epochs=400,
        batch_size=16,
        checkpoint_every=400,
    )
    ctl = train_cnmp(cfg, actions, gammas, tmp_path / "c", progress=False)
    gap = float(np.mean(np.abs(up - down)[..., :6]))
    err = trajectory_error_rad(ctl, actions, gammas, actions[0, 0])
    assert err < 0.2 * gap, (err, gap)
    # through the symbol interface: ints, one start pose, batched positions
    from symjax.models.cnmp import P0_CENTRE, P0_SCALE

    p0 = gammas[[0, n], 8:] * P0_SCALE + np.asarray(P0_CENTRE)  # gamma holds p0 scaled
    traj = ctl.trajectory(5, np.array([0, 1]), p0, actions[0, 0])
    assert traj.shape == (2, T, 7)
    for fam, want in ((0, up.mean(0)), (1, down.mean(0))):
        assert np.mean(np.abs(traj[fam] - want)[..., :6]) < 0.3 * gap


def test_inference_from_the_home_pose_on_data_with_a_constant_joint(debug_cfg, tmp_path):
    """The exploration data never turn wrist 2: it stays at -pi/2 to float noise, while the home
    pose that execution starts from says -1.5708, a few micro-radians away. The generated
    trajectory must not notice: it is the one generated from the recorded start pose, and it
    reproduces the demonstrations."""
    from symjax.sim.scene import HOME_CTRL

    T, n = debug_cfg.sim.T, 16
    rng = np.random.default_rng(0)
    t = np.linspace(0.0, 1.0, T)[None, :, None]
    start = HOME_CTRL.astype(np.float64).copy()
    start[4] = -np.pi / 2  # what the primitives' IK gives
    shape = np.array([1.0, 0.5, -0.8, 0.6, 0.0, -1.0, 0.02])  # joint 4 never moves

    def family(sign):
        amp = rng.uniform(0.4, 0.6, (n, 1, 1))
        x = start + sign * amp * np.sin(np.pi * t) * shape
        x[..., 4] += rng.normal(0.0, 3e-9, x.shape[:2])
        return x.astype(np.float32)

    up, down = family(1.0), family(-1.0)
    actions = np.concatenate([up, down])
    gammas = np.concatenate([_gammas(n, 0, seed=2), _gammas(n, 1, seed=3)])
    assert abs(float(HOME_CTRL[4]) - float(actions[0, 0, 4])) > 3e-6
    cfg = _cfg(
        debug_cfg,
        encoder_hidden=(64, 64),
        decoder_hidden=(64, 64),
        lr=3e-3,
        epochs=300,
        batch_size=16,
        checkpoint_every=300,
    )
    ctl = train_cnmp(cfg, actions, gammas, tmp_path / "c", progress=False)
    gap = float(np.mean(np.abs(up - down)[..., :6]))
    from_home = trajectory_error_rad(ctl, actions, gammas, HOME_CTRL)
    from_data = trajectory_error_rad(ctl, actions, gammas, actions[:, 0])
    assert from_home < 0.2 * gap, (from_home, gap)
    assert abs(from_home - from_data) < 0.01 * gap, (from_home, from_data)
    np.testing.assert_allclose(
        ctl.generate(gammas, np.broadcast_to(HOME_CTRL, (2 * n, 7)))[0],
        ctl.generate(gammas, actions[:, 0])[0],
        atol=1e-3,
    )


def test_train_cnmp_resume_equals_uninterrupted(debug_cfg, tmp_path):
    cfg = _cfg(debug_cfg, epochs=4, checkpoint_every=2)
    actions, gammas = _sines(10, debug_cfg.sim.T), _gammas(10, 1)
    full = train_cnmp(cfg, actions, gammas, tmp_path / "full", progress=False)
    train_cnmp(cfg, actions, gammas, tmp_path / "cut", progress=False, stop_after=2)
    resumed = train_cnmp(cfg, actions, gammas, tmp_path / "cut", progress=False)
    for x, y in zip(jax.tree.leaves(full.params), jax.tree.leaves(resumed.params), strict=True):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-5, atol=1e-6)
    lines = [json.loads(s) for s in (tmp_path / "cut" / "metrics.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in lines] == [1, 2, 3, 4]
    norm = TrajNorm.from_dict(json.loads((tmp_path / "cut" / "norm.json").read_text()))
    np.testing.assert_allclose(norm.mean, full.norm.mean)


def test_scan_and_loop_epochs_agree(debug_cfg, tmp_path):
    actions, gammas = _sines(10, debug_cfg.sim.T), _gammas(10, 0)
    runs = []
    for mode in ("scan", "loop"):
        cfg = dataclasses.replace(
            _cfg(debug_cfg, epochs=2), train=dataclasses.replace(debug_cfg.train, epoch_mode=mode)
        )
        runs.append(train_cnmp(cfg, actions, gammas, tmp_path / mode, progress=False))
    for x, y in zip(*(jax.tree.leaves(r.params) for r in runs), strict=True):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-4, atol=1e-5)


def test_nan_loss_stops_with_epoch_and_step_named(debug_cfg, tmp_path):
    cfg = _cfg(debug_cfg, lr=float("nan"))
    with pytest.raises(TrainingError, match=r"NaN/inf loss at epoch \d+, step \d+"):
        train_cnmp(cfg, _sines(10, debug_cfg.sim.T), _gammas(10, 0), tmp_path / "n", progress=False)


def test_bad_gamma_width_is_refused(debug_cfg, tmp_path):
    with pytest.raises(TrainingError, match="gammas must be"):
        train_cnmp(
            debug_cfg, _sines(4, 10), np.zeros((4, 3), np.float32), tmp_path / "b", progress=False
        )
