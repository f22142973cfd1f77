"""Gumbel-sigmoid bottleneck, stage-1 masking, encoders, and a train step that lowers the loss."""

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from flax import nnx

from symjax.models.bottleneck import binarize, bits_to_int, gumbel_sigmoid, int_to_bits
from symjax.models.effect_net import EffectNet
from symjax.train.losses import effect_loss, position_error_cm
from symjax.train.step import make_epoch_fn, make_step_fn


def test_gumbel_sigmoid_hard_is_binary_with_finite_nonzero_gradient():
    logits = jnp.array([-2.0, -0.3, 0.0, 0.7, 3.0])
    out = gumbel_sigmoid(jax.random.key(0), logits)
    assert set(np.unique(np.asarray(out))) <= {0.0, 1.0}
    g = jax.grad(lambda x: jnp.sum(gumbel_sigmoid(jax.random.key(0), x) * jnp.arange(1.0, 6.0)))(
        logits
    )
    assert np.all(np.isfinite(g)) and np.all(np.abs(np.asarray(g)) > 0)


def test_gumbel_sigmoid_mean_matches_sigmoid_of_logits():
    logits = jnp.array([-2.0, -0.5, 0.0, 1.0, 2.5])
    keys = jax.random.split(jax.random.key(1), 20000)
    samples = jax.vmap(lambda k: gumbel_sigmoid(k, logits))(keys)
    np.testing.assert_allclose(samples.mean(0), jax.nn.sigmoid(logits), atol=0.015)
    soft = jax.vmap(lambda k: gumbel_sigmoid(k, logits, hard=False))(keys)
    assert 0 < float(soft.min()) and float(soft.max()) < 1


def test_binarize_and_bit_helpers():
    np.testing.assert_array_equal(binarize(jnp.array([-1.0, 0.5, 2.0])), [0, 1, 1])
    bits = int_to_bits(jnp.arange(8), 3)
    np.testing.assert_array_equal(bits[5], [1, 0, 1])
    np.testing.assert_array_equal(bits_to_int(bits), np.arange(8))


@pytest.fixture(scope="module")
def net(debug_cfg):
    return EffectNet(debug_cfg.model, debug_cfg.sim.T, False, nnx.Rngs(0))


def test_effect_net_shapes(net, debug_cfg):
    depth, actions = jnp.ones((3, 64, 64)) * 0.5, jnp.ones((3, debug_cfg.sim.T, 7))
    e, zo, za = net(depth, actions, jax.random.key(0))
    assert e.shape == (3, debug_cfg.sim.T, 7)
    assert zo.shape == (3, debug_cfg.model.s_o) and za.shape == (3, debug_cfg.model.s_a)
    e2, zo2, _ = net(depth, actions)  # evaluation: deterministic rounding
    np.testing.assert_array_equal(net(depth, actions)[0], e2)
    assert set(np.unique(np.asarray(zo2))) <= {0.0, 1.0}


def test_stage1_mask_hides_the_masked_action_bits(net, debug_cfg):
    s_a = debug_cfg.model.s_a
    mask = jnp.array([1.0, 1.0] + [0.0] * (s_a - 2))
    zo = jnp.ones((1, debug_cfg.model.s_o))
    za = int_to_bits(jnp.arange(2**s_a), s_a)
    out = net.decode(jnp.tile(zo, (2**s_a, 1)), za, mask)
    # symbols that differ only in masked bits decode identically
    groups = np.asarray(bits_to_int(za[:, :2]))
    for g in range(4):
        rows = np.asarray(out)[groups == g]
        np.testing.assert_allclose(rows, rows[0][None].repeat(len(rows), 0), atol=1e-6)
    unmasked = net.decode(jnp.tile(zo, (2**s_a, 1)), za)
    assert np.abs(np.asarray(unmasked)[groups == 0] - np.asarray(unmasked)[0]).max() > 0
    # and they get no gradient through the decoder
    g = jax.grad(lambda z: jnp.sum(net.decode(zo, z, mask) ** 2))(za[:1])
    np.testing.assert_array_equal(np.asarray(g)[0, 2:], 0.0)


def test_effect_loss_and_position_error_by_hand():
    pred = jnp.zeros((2, 3, 7))
    target = jnp.zeros((2, 3, 7)).at[:, :, 0].set(0.01).at[:, :, 3].set(2.0)
    assert float(effect_loss(pred, target, jnp.ones(7))) == pytest.approx((1e-4 + 4.0) / 7)
    fc = jnp.array([0, 0, 0, 1, 1, 1, 1.0])
    assert float(effect_loss(pred, target, fc)) == pytest.approx(4.0 / 4)
    assert float(position_error_cm(pred, target)) == pytest.approx(1.0)


def _random_batch(T: int, n: int) -> dict:
    """n rows of standardised-looking training data (depth, actions, effects), seed 0."""
    rng = np.random.default_rng(0)
    return {
        "depth": jnp.asarray(rng.uniform(0.4, 0.5, (n, 64, 64)), jnp.float32),
        "actions": jnp.asarray(rng.normal(size=(n, T, 7)), jnp.float32),
        "effects": jnp.asarray(rng.normal(size=(n, T, 7)), jnp.float32),
    }


@pytest.mark.parametrize("fully_connected", [False, True])
def test_jitted_train_step_lowers_the_loss_on_a_fixed_batch(debug_cfg, fully_connected):
    T = debug_cfg.sim.T
    model = EffectNet(debug_cfg.model, T, fully_connected, nnx.Rngs(0))
    graphdef, params, rest = nnx.split(model, nnx.Param, ...)
    tx = optax.adam(3e-3)
    opt = tx.init(params)
    data = _random_batch(T, 8)
    step = jax.jit(make_step_fn(graphdef, tx), donate_argnums=(0, 1))
    idx, ones = jnp.arange(8), jnp.ones(debug_cfg.model.s_a)
    losses = []
    for i in range(60):
        params, opt, loss = step(params, opt, rest, data, idx, jax.random.key(i), ones, jnp.ones(7))
        losses.append(float(loss))
    assert np.mean(losses[-5:]) < 0.8 * np.mean(losses[:5])


@pytest.mark.parametrize("usage_weight", [0.0, 0.3])
def test_a_step_that_does_not_train_objects_leaves_the_object_encoder_as_it_is(
    debug_cfg, usage_weight
):
    T = debug_cfg.sim.T
    model = EffectNet(debug_cfg.model, T, False, nnx.Rngs(0))
    graphdef, params, rest = nnx.split(model, nnx.Param, ...)
    tx = optax.adam(3e-3)
    data = _random_batch(T, 8)
    idx, ones = jnp.arange(8), jnp.ones(debug_cfg.model.s_a)
    moved = {}
    for train_objects in (True, False):
        step = jax.jit(make_step_fn(graphdef, tx, None, usage_weight, train_objects))
        p, o = params, tx.init(params)
        for i in range(3):
            p, o, _ = step(p, o, rest, data, idx, jax.random.key(i), ones, jnp.ones(7))
        moved[train_objects] = {
            part: max(
                float(jnp.abs(a - b).max())
                for a, b in zip(
                    jax.tree.leaves(p[part]), jax.tree.leaves(params[part]), strict=True
                )
            )
            for part in ("object_encoder", "action_encoder", "decoder")
        }
    assert moved[True]["object_encoder"] > 0
    assert moved[False]["object_encoder"] == 0.0  # exactly: Adam of zero gradients moves nothing
    assert moved[False]["action_encoder"] > 0 and moved[False]["decoder"] > 0


def test_scan_epoch_equals_the_same_steps(debug_cfg):
    from symjax.train.loop import make_epoch_runner

    T = debug_cfg.sim.T
    model = EffectNet(debug_cfg.model, T, False, nnx.Rngs(0))
    graphdef, params, rest = nnx.split(model, nnx.Param, ...)
    tx = optax.adam(1e-3)
    data = _random_batch(T, 12)
    stack = lambda t: jax.tree.map(lambda x: jnp.stack([x, x]), t)  # noqa: E731
    keys = jnp.stack([jax.random.key(0), jax.random.key(1)])
    args = (rest, data, keys, jnp.ones(debug_cfg.model.s_a), jnp.ones(7))
    out = {}
    for mode in ("scan", "loop"):
        p, o = stack(params), jax.vmap(tx.init)(stack(params))
        out[mode] = make_epoch_runner(graphdef, tx, 4, 12, mode)(p, o, *args)
    np.testing.assert_allclose(out["scan"][2], out["loop"][2], rtol=1e-4)
    assert make_epoch_fn  # the scanned epoch is the one tested above
