"""The effect-prediction network: object and action encoders, binary bottlenecks, decoder."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import nnx

from symjax.config import ModelConfig
from symjax.models.bottleneck import binarize, gumbel_sigmoid
from symjax.models.decoder import Decoder
from symjax.models.encoders import ActionEncoder, FcActionEncoder, ObjectEncoder


class EffectNet(nnx.Module):
    """(depth [..., 64, 64], actions [..., T, 7])
    -> (effects [..., T, 7], z_o [..., s_o], z_a [..., s_a]).

    `action_mask` [s_a] (1 = bit used) zeroes masked action bits before the decoder: in stage 1 the
    decoder cannot see them, so they carry no gradient from the effect loss.
    """

    def __init__(
        self, cfg: ModelConfig, T: int, fully_connected: bool, rngs: nnx.Rngs, depth_size: int = 64
    ):
        self.object_encoder = ObjectEncoder(cfg.s_o, cfg.cnn_channels, depth_size, rngs)
        if fully_connected:
            self.action_encoder = FcActionEncoder(cfg.s_a, T, cfg.fc_hidden, rngs)
        else:
            self.action_encoder = ActionEncoder(
                cfg.s_a, T, cfg.d_model, cfg.n_heads, cfg.n_layers, rngs, cfg.action_velocity
            )
        self.decoder = Decoder(cfg.s_o + cfg.s_a, T, cfg.decoder_hidden, rngs)
        self.tau = cfg.tau

    def logits(self, depth, actions):
        """Bottleneck logits (z_o [..., s_o], z_a [..., s_a]) before binarisation."""
        return self.object_encoder(depth), self.action_encoder(actions)

    def symbols(self, depth, actions, key=None, logits=None):
        """Hard symbols: Gumbel-sigmoid samples when `key` is given (training), else rounded
        logits. `logits`: the encoders' output when the caller has it already."""
        lo, la = self.logits(depth, actions) if logits is None else logits
        if key is None:
            return binarize(lo), binarize(la)
        ko, ka = jax.random.split(key)
        return gumbel_sigmoid(ko, lo, self.tau), gumbel_sigmoid(ka, la, self.tau)

    def decode(self, z_o: jax.Array, z_a: jax.Array, action_mask=None) -> jax.Array:
        if action_mask is not None:
            z_a = z_a * action_mask
        return self.decoder(jnp.concatenate([z_o, z_a], axis=-1))

    def __call__(self, depth, actions, key=None, action_mask=None):
        z_o, z_a = self.symbols(depth, actions, key)
        return self.decode(z_o, z_a, action_mask), z_o, z_a
