"""DDPM noise schedule, DDPM / DDIM sampling steps and the power-decay EMA, in pure JAX.

The formulas follow the schedulers the reference Diffusion Policy uses (diffusers'
DDPMScheduler with beta_schedule="squaredcos_cap_v2", variance_type="fixed_small",
prediction_type="epsilon", clip_sample=True, and DDIMScheduler with eta=0, set_alpha_to_one=True),
with "leading" timestep spacing, and the reference's EMAModel (inv_gamma=1, update_after_step=0).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

SAMPLERS = ("ddpm", "ddim")


def squaredcos_cap_v2(n: int, max_beta: float = 0.999) -> np.ndarray:
    """betas [n] of the cosine schedule (Nichol & Dhariwal 2021):
    beta_i = min(1 - abar((i+1)/n) / abar(i/n), max_beta), abar(s) = cos((s + 0.008)/1.008 pi/2)^2.
    """

    def abar(s):
        return math.cos((s + 0.008) / 1.008 * math.pi / 2) ** 2

    return np.array(
        [min(1 - abar((i + 1) / n) / abar(i / n), max_beta) for i in range(n)], np.float64
    )


def alphas_cumprod(n: int) -> np.ndarray:
    """prod_{j<=i} (1 - beta_j) [n], float32."""
    return np.cumprod(1.0 - squaredcos_cap_v2(n)).astype(np.float32)


def inference_timesteps(n_train: int, n_inference: int) -> np.ndarray:
    """Denoising steps [n_inference], descending ("leading" spacing: 0, r, 2r, ... reversed,
    r = n_train // n_inference)."""
    if not 1 <= n_inference <= n_train:
        raise ValueError(f"inference steps must lie in 1..{n_train}, got {n_inference}")
    return (np.arange(n_inference) * (n_train // n_inference))[::-1].astype(np.int32)


def add_noise(acp: jax.Array, x0: jax.Array, noise: jax.Array, t: jax.Array) -> jax.Array:
    """Forward process q(x_t | x_0). x0, noise [B, ...], t [B] int."""
    a = acp[t].reshape((-1,) + (1,) * (x0.ndim - 1))
    return jnp.sqrt(a) * x0 + jnp.sqrt(1.0 - a) * noise


def _alphas(acp, t, prev_t):
    a_t = acp[t]
    a_prev = jnp.where(prev_t >= 0, acp[jnp.maximum(prev_t, 0)], 1.0)
    return a_t, a_prev


def _x0(x, eps, a_t, clip: bool):
    x0 = (x - jnp.sqrt(1.0 - a_t) * eps) / jnp.sqrt(a_t)
    return jnp.clip(x0, -1.0, 1.0) if clip else x0


def ddpm_step(acp, eps, t, prev_t, x, key, clip: bool = True) -> jax.Array:
    """One ancestral step x_t -> x_prev_t from the predicted noise eps (same shape as x);
    t, prev_t scalar ints (prev_t < 0 at the last step, where no noise is added)."""
    a_t, a_prev = _alphas(acp, t, prev_t)
    alpha = a_t / a_prev
    beta = 1.0 - alpha
    x0 = _x0(x, eps, a_t, clip)
    mean = (jnp.sqrt(a_prev) * beta * x0 + jnp.sqrt(alpha) * (1.0 - a_prev) * x) / (1.0 - a_t)
    var = jnp.maximum((1.0 - a_prev) / (1.0 - a_t) * beta, 1e-20)
    noise = jax.random.normal(key, x.shape, x.dtype)
    return mean + jnp.where(t > 0, jnp.sqrt(var), 0.0) * noise


def ddim_step(acp, eps, t, prev_t, x, clip: bool = True) -> jax.Array:
    """One deterministic DDIM step (eta = 0) x_t -> x_prev_t."""
    a_t, a_prev = _alphas(acp, t, prev_t)
    x0 = _x0(x, eps, a_t, clip)
    return jnp.sqrt(a_prev) * x0 + jnp.sqrt(1.0 - a_prev) * eps


def sample(
    eps_fn: Callable[[jax.Array, jax.Array], jax.Array],
    key: jax.Array,
    shape: tuple[int, ...],
    acp: jax.Array,
    timesteps: np.ndarray,
    sampler: str = "ddpm",
    clip: bool = True,
) -> jax.Array:
    """Denoise Gaussian noise of `shape` ([B, T, D]) through `timesteps` (descending, from
    inference_timesteps) with eps_fn(x [B, T, D], t [B]) -> eps. Returns x_0 (in [-1, 1] when
    clip). A lax.scan over the steps; the caller jits."""
    if sampler not in SAMPLERS:
        raise ValueError(f"unknown sampler {sampler!r}: choose ddpm or ddim")
    ts = np.asarray(timesteps, np.int32)
    prev = np.append(ts[1:], -1).astype(np.int32)
    k0, k_steps = jax.random.split(key)
    x = jax.random.normal(k0, shape, jnp.float32)

    def body(x, inp):
        t, p, k = inp
        eps = eps_fn(x, jnp.full((shape[0],), t))
        if sampler == "ddpm":
            return ddpm_step(acp, eps, t, p, x, k, clip), None
        return ddim_step(acp, eps, t, p, x, clip), None

    keys = jax.random.split(k_steps, len(ts))
    x, _ = jax.lax.scan(body, x, (jnp.asarray(ts), jnp.asarray(prev), keys))
    return x


def ema_decay(step: jax.Array, power: float, max_value: float) -> jax.Array:
    """The reference EMAModel's decay before optimisation step `step` (0-based):
    s = max(0, step - 1); 0 if s == 0 else min(1 - (1 + s)^-power, max_value)."""
    s = jnp.maximum(jnp.asarray(step, jnp.float32) - 1.0, 0.0)
    value = jnp.clip(1.0 - (1.0 + s) ** -power, 0.0, max_value)
    return jnp.where(s <= 0, 0.0, value)


def ema_update(ema, params, decay: jax.Array):
    """ema <- decay * ema + (1 - decay) * params, leaf by leaf."""
    return jax.tree.map(lambda e, p: decay * e + (1.0 - decay) * p, ema, params)
