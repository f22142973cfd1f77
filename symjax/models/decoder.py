"""Decoder: the concatenated symbols (z_o || z_a) -> the effect trajectory [T, 7] (standardised)."""

from __future__ import annotations

import jax
from flax import nnx


class Decoder(nnx.Module):
    """MLP from s_o + s_a bits to T x 7 effect values."""

    def __init__(self, s_in: int, T: int, hidden: tuple[int, ...], rngs: nnx.Rngs):
        sizes = (s_in,) + tuple(hidden)
        self.layers = nnx.List(
            [nnx.Linear(a, b, rngs=rngs) for a, b in zip(sizes[:-1], sizes[1:], strict=True)]
        )
        self.out = nnx.Linear(sizes[-1], T * 7, rngs=rngs)
        self.T = T

    def __call__(self, r: jax.Array) -> jax.Array:
        x = r
        for layer in self.layers:
            x = jax.nn.relu(layer(x))
        return self.out(x).reshape(r.shape[:-1] + (self.T, 7))
