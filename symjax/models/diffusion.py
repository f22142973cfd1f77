"""Diffusion Policy networks (Chi et al., RSS 2023): ConditionalUnet1D with FiLM, conditioning."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from flax import nnx

from symjax.models.resnet import ImageEncoder


def mish(x: jax.Array) -> jax.Array:
    return x * jnp.tanh(jax.nn.softplus(x))


def sinusoidal_embedding(t: jax.Array, dim: int) -> jax.Array:
    """Diffusion-step embedding [B, dim] of steps t [B] (the reference's SinusoidalPosEmb)."""
    half = dim // 2
    freqs = jnp.exp(jnp.arange(half) * -(math.log(10000.0) / (half - 1)))
    x = jnp.asarray(t, jnp.float32)[:, None] * freqs[None, :]
    return jnp.concatenate([jnp.sin(x), jnp.cos(x)], axis=-1)


def _groups(channels: int, n_groups: int) -> int:
    return math.gcd(channels, n_groups)


class Conv1dBlock(nnx.Module):
    """Conv1d -> GroupNorm -> Mish on [B, L, C] (channels last)."""

    def __init__(self, c_in: int, c_out: int, kernel: int, n_groups: int, rngs: nnx.Rngs):
        pad = kernel // 2
        self.conv = nnx.Conv(c_in, c_out, (kernel,), padding=((pad, pad),), rngs=rngs)
        self.norm = nnx.GroupNorm(c_out, num_groups=_groups(c_out, n_groups), rngs=rngs)

    def __call__(self, x: jax.Array) -> jax.Array:
        return mish(self.norm(self.conv(x)))


class ResBlock1D(nnx.Module):
    """ConditionalResidualBlock1D: two Conv1dBlocks, FiLM (per-channel scale and bias predicted
    from the condition) after the first, a 1x1 conv on the residual when the width changes."""

    def __init__(self, c_in, c_out, cond_dim: int, kernel: int, n_groups: int, rngs: nnx.Rngs):
        self.block1 = Conv1dBlock(c_in, c_out, kernel, n_groups, rngs)
        self.block2 = Conv1dBlock(c_out, c_out, kernel, n_groups, rngs)
        self.film = nnx.Linear(cond_dim, 2 * c_out, rngs=rngs)
        self.residual = nnx.Conv(c_in, c_out, (1,), rngs=rngs) if c_in != c_out else None

    def __call__(self, x: jax.Array, cond: jax.Array) -> jax.Array:
        """x [B, L, c_in], cond [B, cond_dim] -> [B, L, c_out]."""
        scale, bias = jnp.split(self.film(mish(cond))[:, None, :], 2, axis=-1)
        out = self.block2(scale * self.block1(x) + bias)
        return out + (x if self.residual is None else self.residual(x))


class ConditionalUnet1D(nnx.Module):
    """Noise-prediction U-Net over the action horizon, as the reference's ConditionalUnet1D
    (global condition, cond_predict_scale=True): sample [B, L, D], step [B], global_cond [B, G]
    -> [B, L, D].

    The reference needs L divisible by 2^(len(down_dims) - 1); here the sample is edge-padded to
    the next such length and the output cropped back, so any horizon works.
    """

    def __init__(
        self,
        input_dim: int,
        global_cond_dim: int,
        step_embed_dim: int,
        down_dims: tuple[int, ...],
        kernel: int,
        n_groups: int,
        rngs: nnx.Rngs,
    ):
        dsed = step_embed_dim
        self.dsed = dsed
        self.step_mlp1 = nnx.Linear(dsed, 4 * dsed, rngs=rngs)
        self.step_mlp2 = nnx.Linear(4 * dsed, dsed, rngs=rngs)
        cond = dsed + global_cond_dim
        dims = (input_dim,) + tuple(down_dims)
        in_out = list(zip(dims[:-1], dims[1:], strict=True))
        self.n_down = len(in_out)

        def res(a, b):
            return ResBlock1D(a, b, cond, kernel, n_groups, rngs)

        self.down = nnx.List(
            [
                nnx.List(
                    [res(a, b), res(b, b)]
                    + (
                        [nnx.Conv(b, b, (3,), strides=2, padding=((1, 1),), rngs=rngs)]
                        if i < len(in_out) - 1
                        else []
                    )
                )
                for i, (a, b) in enumerate(in_out)
            ]
        )
        self.mid = nnx.List([res(dims[-1], dims[-1]), res(dims[-1], dims[-1])])
        self.up = nnx.List(
            [
                nnx.List(
                    [
                        res(2 * b, a),
                        res(a, a),
                        nnx.ConvTranspose(a, a, (4,), strides=2, padding=((2, 2),), rngs=rngs),
                    ]
                )
                for a, b in reversed(in_out[1:])
            ]
        )
        self.final_block = Conv1dBlock(down_dims[0], down_dims[0], kernel, n_groups, rngs)
        self.final_conv = nnx.Conv(down_dims[0], input_dim, (1,), rngs=rngs)

    def __call__(self, sample: jax.Array, step: jax.Array, global_cond: jax.Array) -> jax.Array:
        L = sample.shape[1]
        mult = 2 ** (self.n_down - 1)
        pad = (-L) % mult
        x = jnp.pad(sample, ((0, 0), (0, pad), (0, 0)), mode="edge")
        step = jnp.broadcast_to(jnp.asarray(step), (sample.shape[0],))
        emb = self.step_mlp2(mish(self.step_mlp1(sinusoidal_embedding(step, self.dsed))))
        cond = jnp.concatenate([emb, global_cond], axis=-1)
        skips = []
        for level in self.down:
            x = level[1](level[0](x, cond), cond)
            skips.append(x)
            if len(level) == 3:
                x = level[2](x)
        for block in self.mid:
            x = block(x, cond)
        for res1, res2, upsample in self.up:
            x = upsample(res2(res1(jnp.concatenate([x, skips.pop()], axis=-1), cond), cond))
        return self.final_conv(self.final_block(x))[:, :L]


class DiffusionPolicyNet(nnx.Module):
    """eps-prediction network of the hybrid image policy (obs_as_global_cond): the condition
    [ImageEncoder(depth crop) [B, image_embed_dim], lowdim [B, L]] conditions a ConditionalUnet1D
    over the action chunk: (noisy [B, H, 7], step [B], cond) -> predicted noise [B, H, 7].

    The reference encodes each of the n_obs observation steps (image feature and low-dimensional
    state) and concatenates them; here every step of a window shares one depth image (the dataset
    holds one per interaction), so the image feature enters once and `lowdim` carries the
    per-step positions and commands (symjax.baselines.dp_windows.obs_lowdim).

    With cfg.obs == "lowdim" there is no image encoder: the condition is `lowdim` alone, as in
    the reference's low-dimensional policy (diffusion_unet_lowdim, obs_as_global_cond)."""

    def __init__(self, cfg, lowdim: int, rngs: nnx.Rngs, action_dim: int = 7):
        """cfg: symjax.config.DiffusionConfig."""
        image = cfg.obs == "image"
        self.encoder = (
            ImageEncoder(
                cfg.resnet_widths,
                cfg.resnet_blocks,
                cfg.stem_pool,
                cfg.num_keypoints,
                cfg.image_embed_dim,
                rngs,
            )
            if image
            else None
        )
        self.unet = ConditionalUnet1D(
            action_dim,
            (cfg.image_embed_dim if image else 0) + lowdim,
            cfg.step_embed_dim,
            cfg.down_dims,
            cfg.kernel_size,
            cfg.n_groups,
            rngs,
        )

    @property
    def uses_image(self) -> bool:
        return self.encoder is not None

    def condition(self, depth: jax.Array | None, lowdim: jax.Array) -> jax.Array:
        """depth [B, h, w] (standardised, cropped; None without an encoder), lowdim [B, L]
        -> [B, image_embed_dim + L] ([B, L] without an encoder)."""
        if self.encoder is None:
            return lowdim
        return jnp.concatenate([self.encoder(depth), lowdim], axis=-1)

    def __call__(self, noisy: jax.Array, step: jax.Array, cond: jax.Array) -> jax.Array:
        return self.unet(noisy, step, cond)
