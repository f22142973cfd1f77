"""CNMP (Seker et al., RSS 2019): joint trajectories conditioned on gamma = [z_a, z_o, p_0]."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import nnx

from symjax.config import CnmpConfig

N_JOINTS = 7  # 6 UR10e joints (rad) + gripper opening (m)


def _linears(sizes: tuple[int, ...], rngs: nnx.Rngs) -> nnx.List:
    return nnx.List(
        [nnx.Linear(a, b, rngs=rngs) for a, b in zip(sizes[:-1], sizes[1:], strict=True)]
    )


# p_0 enters gamma centred on the exploration area and in decimetres, so that its few-cm
# variations weigh as much as a symbol bit (in metres the network all but ignored them).
P0_CENTRE = (0.65, 0.0, 0.0)
P0_SCALE = 0.1


def gammas_from_symbols(z_o_bits, z_a_bits, p0) -> jax.Array:
    """Task parameters gamma [N, s_a + s_o + 3] = [z_a, z_o, p_0] from z_o_bits [N, s_o],
    z_a_bits [N, s_a] in {0, 1} and initial object positions p0 [N, 3] (m, scaled as P0_*)."""
    p0 = (jnp.asarray(p0, jnp.float32) - jnp.asarray(P0_CENTRE)) / P0_SCALE
    parts = [jnp.asarray(x, jnp.float32) for x in (z_a_bits, z_o_bits)] + [p0]
    return jnp.concatenate(parts, axis=-1)


def time_of(k: jax.Array, T: int) -> jax.Array:
    """Control-point index k [...] -> phase t = k / (T - 1) in [0, 1]."""
    return k.astype(jnp.float32) / max(T - 1, 1)


class CNMP(nnx.Module):
    """(obs [..., n_obs, 1 + 7 + G], obs_mask [..., n_obs], t_target [..., n_tgt, 1])
    -> (mean [..., n_tgt, 7], std [..., n_tgt, 7]) on standardised joint angles.

    An observation is (t, theta_t, gamma). The encoder MLP (ReLU between layers, linear last) maps
    each to r_i; the latent L is the mean of r_i over the unmasked observations; the decoder MLP
    maps (L, t_target) to a diagonal Gaussian, std = softplus(raw) + min_std.
    """

    def __init__(self, gamma_dim: int, cfg: CnmpConfig, rngs: nnx.Rngs):
        self.gamma_dim = gamma_dim
        self.min_std = cfg.min_std
        self.encoder = _linears((1 + N_JOINTS + gamma_dim,) + tuple(cfg.encoder_hidden), rngs)
        self.decoder = _linears((cfg.encoder_hidden[-1] + 1,) + tuple(cfg.decoder_hidden), rngs)
        self.head = nnx.Linear(cfg.decoder_hidden[-1], 2 * N_JOINTS, rngs=rngs)

    def encode(self, obs: jax.Array, obs_mask: jax.Array) -> jax.Array:
        """Latent L [..., H]: masked mean of the encoded observations (0 if none is unmasked)."""
        r = obs
        for i, layer in enumerate(self.encoder):
            r = layer(r)
            if i < len(self.encoder) - 1:
                r = jax.nn.relu(r)
        keep = obs_mask[..., None] > 0
        # where, not multiply: padded rows may hold anything, inf included
        r = jnp.where(keep, r, 0.0)
        return r.sum(axis=-2) / jnp.maximum(keep.sum(axis=-2), 1)

    def decode(self, latent: jax.Array, t_target: jax.Array) -> tuple[jax.Array, jax.Array]:
        """latent [..., H], t_target [..., n_tgt, 1] (batch axes broadcast) -> (mean, std)."""
        batch = jnp.broadcast_shapes(latent.shape[:-1], t_target.shape[:-2])
        n = t_target.shape[-2]
        x = jnp.concatenate(
            [
                jnp.broadcast_to(latent[..., None, :], batch + (n, latent.shape[-1])),
                jnp.broadcast_to(t_target, batch + (n, 1)).astype(latent.dtype),
            ],
            axis=-1,
        )
        for layer in self.decoder:
            x = jax.nn.relu(layer(x))
        mean, raw = jnp.split(self.head(x), 2, axis=-1)
        return mean, jax.nn.softplus(raw) + self.min_std

    def __call__(self, obs: jax.Array, obs_mask: jax.Array, t_target: jax.Array):
        return self.decode(self.encode(obs, obs_mask), t_target)


def generate(model: CNMP, gamma: jax.Array, theta0: jax.Array, T: int):
    """The paper's inference: context = the single observation (t=0, theta_0, gamma), queried at
    every control point t_k = k / (T - 1). gamma [..., G], theta0 [..., 7] (standardised; batch
    axes broadcast) -> (mean [..., T, 7], std [..., T, 7]) standardised."""
    gamma, theta0 = jnp.asarray(gamma, jnp.float32), jnp.asarray(theta0, jnp.float32)
    batch = jnp.broadcast_shapes(gamma.shape[:-1], theta0.shape[:-1])
    obs = jnp.concatenate(
        [
            jnp.zeros(batch + (1,)),
            jnp.broadcast_to(theta0, batch + theta0.shape[-1:]),
            jnp.broadcast_to(gamma, batch + gamma.shape[-1:]),
        ],
        axis=-1,
    )[..., None, :]
    return model(obs, jnp.ones(batch + (1,)), time_of(jnp.arange(T), T)[:, None])
