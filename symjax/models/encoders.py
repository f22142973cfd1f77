"""Object encoder (CNN on depth), action encoders (Transformer; MLP) -> symbol logits."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import nnx


class ObjectEncoder(nnx.Module):
    """Depth image [..., 64, 64] (m) -> s_o logits. Stride-2 3x3 convolutions, ReLU, then a
    linear."""

    def __init__(self, s_o: int, channels: tuple[int, ...], size: int, rngs: nnx.Rngs):
        chans = (1,) + tuple(channels)
        self.convs = nnx.List(
            [
                nnx.Conv(a, b, (3, 3), strides=2, rngs=rngs)
                for a, b in zip(chans[:-1], chans[1:], strict=True)
            ]
        )
        side = size
        for _ in channels:
            side = (side + 1) // 2
        self.head = nnx.Linear(side * side * chans[-1], s_o, rngs=rngs)

    def __call__(self, depth: jax.Array) -> jax.Array:
        # depth is ~0.3-0.5 m everywhere: centre it so the first layer sees the object's relief
        x = (depth - jnp.mean(depth, axis=(-2, -1), keepdims=True))[..., None] * 10.0
        for conv in self.convs:
            x = jax.nn.relu(conv(x))
        return self.head(x.reshape(x.shape[:-3] + (-1,)))


def sinusoidal_encoding(T: int, d: int) -> jax.Array:
    """Transformer positional encoding [T, d] (Vaswani et al.)."""
    pos = jnp.arange(T)[:, None]
    i = jnp.arange(d // 2)[None, :]
    angle = pos / (10000 ** (2 * i / d))
    return jnp.concatenate([jnp.sin(angle), jnp.cos(angle)], axis=-1)


class TransformerBlock(nnx.Module):
    """Pre-norm self-attention + MLP block."""

    def __init__(self, d: int, n_heads: int, rngs: nnx.Rngs):
        self.ln1 = nnx.LayerNorm(d, rngs=rngs)
        self.attn = nnx.MultiHeadAttention(n_heads, d, decode=False, rngs=rngs)
        self.ln2 = nnx.LayerNorm(d, rngs=rngs)
        self.mlp1 = nnx.Linear(d, 2 * d, rngs=rngs)
        self.mlp2 = nnx.Linear(2 * d, d, rngs=rngs)

    def __call__(self, x: jax.Array) -> jax.Array:
        h = self.ln1(x)
        x = x + self.attn(h, h, h)
        return x + self.mlp2(jax.nn.gelu(self.mlp1(self.ln2(x))))


class ActionEncoder(nnx.Module):
    """Joint trajectory [..., T, 7] -> s_a logits: linear embedding + sinusoidal positions,
    Transformer blocks, mean pooling over time, linear head. With `velocity` each control point
    is embedded with its change from the previous one: the direction a primitive moves in is
    then read at each point, not only by comparing points that attention must find."""

    def __init__(
        self, s_a: int, T: int, d: int, n_heads: int, n_layers: int, rngs: nnx.Rngs,
        velocity: bool = False,
    ):  # fmt: skip
        self.velocity = velocity
        self.embed = nnx.Linear(14 if velocity else 7, d, rngs=rngs)
        self.pos = nnx.Variable(sinusoidal_encoding(T, d))  # fixed, not trained
        self.blocks = nnx.List([TransformerBlock(d, n_heads, rngs) for _ in range(n_layers)])
        self.ln = nnx.LayerNorm(d, rngs=rngs)
        self.head = nnx.Linear(d, s_a, rngs=rngs)

    def __call__(self, actions: jax.Array) -> jax.Array:
        if self.velocity:
            prev = jnp.concatenate([actions[..., :1, :], actions[..., :-1, :]], axis=-2)
            actions = jnp.concatenate([actions, actions - prev], axis=-1)
        x = self.embed(actions) + self.pos[...]
        for block in self.blocks:
            x = block(x)
        return self.head(self.ln(x).mean(axis=-2))


class FcActionEncoder(nnx.Module):
    """Table I's fully-connected variant: the flattened trajectory through an MLP -> s_a logits."""

    def __init__(self, s_a: int, T: int, hidden: tuple[int, ...], rngs: nnx.Rngs):
        sizes = (T * 7,) + tuple(hidden)
        self.layers = nnx.List(
            [nnx.Linear(a, b, rngs=rngs) for a, b in zip(sizes[:-1], sizes[1:], strict=True)]
        )
        self.head = nnx.Linear(sizes[-1], s_a, rngs=rngs)

    def __call__(self, actions: jax.Array) -> jax.Array:
        x = actions.reshape(actions.shape[:-2] + (-1,))
        for layer in self.layers:
            x = jax.nn.relu(layer(x))
        return self.head(x)
