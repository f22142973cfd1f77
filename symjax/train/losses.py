"""The effect loss (the paper's Eq. 4) with a channel mask for the two stages; the CNMP's NLL."""

from __future__ import annotations

import jax
import jax.numpy as jnp

POSITION, FORCE, CONTACT = slice(0, 3), slice(3, 6), slice(6, 7)
ALL_CHANNELS = (1.0,) * 7
FORCE_CONTACT = (0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0)  # stage 1


def effect_loss(pred: jax.Array, target: jax.Array, channel_mask: jax.Array) -> jax.Array:
    """Eq. 4 on standardised effects: (1/T) sum_t ||e_hat_t - e_t||^2 over the masked channels,
    divided by the number of channels used (so both stages have comparable scales), averaged over
    the batch. pred, target [B, T, 7]; channel_mask [7] -> []."""
    sq = jnp.square(pred - target) * channel_mask
    return jnp.mean(jnp.sum(sq, axis=-1)) / jnp.sum(channel_mask)


def position_error_cm(pred_m: jax.Array, target_m: jax.Array) -> jax.Array:
    """The paper's effect prediction error: mean over samples and time of the L1 norm over xyz of
    the position effect, in cm. pred_m, target_m [N, T, >=3] in metres."""
    return 100.0 * jnp.mean(jnp.sum(jnp.abs(pred_m[..., POSITION] - target_m[..., POSITION]), -1))


def code_usage_entropy(logits: jax.Array, bit_mask: jax.Array | None = None) -> jax.Array:
    """Entropy of the batch's code usage, normalised to [0, 1]: the bits' probabilities
    sigmoid(logits) [B, K] give each sample a distribution over the codes of the bits that
    bit_mask [K] keeps (1 = used), their mean over the batch is how often each code is used, and
    its entropy over log(#codes) is 1 when every code is used equally, 0 when one code takes
    every sample (a collapsed bottleneck). -> []."""
    B, K = logits.shape
    keep = jnp.ones(K) if bit_mask is None else jnp.asarray(bit_mask, logits.dtype)
    p = jax.nn.sigmoid(logits)
    p = jnp.where(keep > 0, p, 1.0)  # a masked bit is always 1: its codes merge
    codes = ((jnp.arange(2**K)[:, None] >> jnp.arange(K - 1, -1, -1)) & 1).astype(p.dtype)
    # log q_i(c) = sum_k c_k log p_ik + (1 - c_k) log(1 - p_ik), in a stable form
    log_p = jnp.log(jnp.clip(p, 1e-7, 1.0))
    log_1mp = jnp.log(jnp.clip(1.0 - p, 1e-7, 1.0))
    log_q = log_p @ codes.T + log_1mp @ (1.0 - codes).T  # [B, 2^K]
    usage = jnp.mean(jnp.exp(log_q), axis=0)
    h = -jnp.sum(usage * jnp.log(jnp.clip(usage, 1e-12, 1.0)))
    return h / jnp.maximum(jnp.sum(keep) * jnp.log(2.0), 1e-12)


def gaussian_nll(
    mean: jax.Array, std: jax.Array, target: jax.Array, target_mask: jax.Array | None = None
) -> jax.Array:
    """Mean negative log-likelihood of target under N(mean, diag std^2): summed over the joint axis
    (one diagonal Gaussian per point, as in CNMP), averaged over the (unmasked) target points.
    mean, std, target [..., n_tgt, 7]; target_mask [..., n_tgt] (1 = counted) -> []."""
    z = (target - mean) / std
    nll = jnp.sum(0.5 * jnp.square(z) + jnp.log(std) + 0.5 * jnp.log(2 * jnp.pi), axis=-1)
    if target_mask is None:
        return jnp.mean(nll)
    keep = jnp.broadcast_to(target_mask > 0, nll.shape)
    return jnp.sum(jnp.where(keep, nll, 0.0)) / jnp.maximum(keep.sum(), 1)
