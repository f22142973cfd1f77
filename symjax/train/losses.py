"""The effect loss (the paper's Eq. 4) with a channel mask for the two stages."""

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
