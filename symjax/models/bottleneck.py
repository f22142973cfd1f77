"""Gumbel-sigmoid binary bottleneck (the paper's Eq. 3) and symbol <-> bit-vector helpers."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def gumbel_sigmoid(
    key: jax.Array, logits: jax.Array, tau: float = 1.0, hard: bool = True
) -> jax.Array:
    """Relaxed Bernoulli sample, straight-through rounded when `hard`. logits: [..., K].

    Eq. 3: GS(x) = sigmoid((x + g) / tau) with g the difference of two Gumbel(0, 1) draws,
    g = log(log u2 / log u1) for u1, u2 ~ U(0, 1) -- Logistic(0, 1) noise, so at tau = 1 the hard
    sample is 1 with probability sigmoid(x). The forward value of a hard sample is exactly 0 or 1;
    the gradient is that of the soft sample (straight-through).
    """
    k1, k2 = jax.random.split(key)
    u1 = jax.random.uniform(k1, logits.shape, minval=1e-6, maxval=1 - 1e-6)
    u2 = jax.random.uniform(k2, logits.shape, minval=1e-6, maxval=1 - 1e-6)
    g = jnp.log(jnp.log(u2) / jnp.log(u1))
    soft = jax.nn.sigmoid((logits + g) / tau)
    if not hard:
        return soft
    return soft + jax.lax.stop_gradient((soft > 0.5).astype(soft.dtype) - soft)


def binarize(logits: jax.Array) -> jax.Array:
    """Deterministic symbols at evaluation: bit = 1 where sigmoid(logit) > 0.5.

    [..., K] in {0, 1}."""
    return (logits > 0).astype(logits.dtype)


def bits_to_int(bits) -> jax.Array:
    """[..., K] {0,1} -> integer symbol [...], most significant bit first."""
    bits = jnp.asarray(bits)
    weights = 2 ** jnp.arange(bits.shape[-1] - 1, -1, -1)
    return jnp.sum(jnp.round(bits).astype(jnp.int32) * weights, axis=-1)


def int_to_bits(symbol, k: int) -> jax.Array:
    """Integer symbol [...] -> [..., k] float {0, 1}, most significant bit first."""
    symbol = jnp.asarray(symbol)
    shifts = jnp.arange(k - 1, -1, -1)
    return ((symbol[..., None] >> shifts) & 1).astype(jnp.float32)
