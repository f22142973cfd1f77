"""The CNMP's pure training core: context/target sampling, one optimiser step, a scanned epoch."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax
from flax import nnx
from jax.sharding import Mesh

from symjax.models.cnmp import time_of
from symjax.sharding import constrain_batch
from symjax.train.losses import gaussian_nll
from symjax.train.step import apply_grads, scan_epoch


def sample_batch(
    key: jax.Array,
    trajs: jax.Array,
    gammas: jax.Array,
    idx: jax.Array,
    max_context: int,
    n_targets: int,
) -> dict[str, jax.Array]:
    """Observations and targets for demonstrations idx [B] of trajs [N, T, 7] (standardised) with
    task parameters gammas [N, G]. Per sample: n_obs ~ U{1..max_context} observations, the first at
    t = 0 (padded to max_context, the rest masked) and n_targets targets, both at control points
    drawn uniformly (with replacement) over the T points. -> obs [B, max_context, 1 + 7 + G],
    obs_mask [B, max_context], t_target [B, n_targets, 1], target [B, n_targets, 7]."""
    B, T = idx.shape[0], trajs.shape[1]
    k_n, k_obs, k_tgt = jax.random.split(key, 3)
    n_obs = jax.random.randint(k_n, (B, 1), 1, max_context + 1)
    # the first observation is always t = 0: at inference it is the only one (the start pose,
    # which every demonstration shares), so the decoder must learn to read gamma, not later theta
    k_o = jax.random.randint(k_obs, (B, max_context), 0, T).at[:, 0].set(0)
    k_t = jax.random.randint(k_tgt, (B, n_targets), 0, T)
    rows = idx[:, None]
    gamma = jnp.broadcast_to(gammas[idx][:, None, :], (B, max_context, gammas.shape[-1]))
    obs = jnp.concatenate([time_of(k_o, T)[..., None], trajs[rows, k_o], gamma], axis=-1)
    return {
        "obs": obs,
        "obs_mask": (jnp.arange(max_context) < n_obs).astype(trajs.dtype),
        "t_target": time_of(k_t, T)[..., None],
        "target": trajs[rows, k_t],
    }


def random_batches(key: jax.Array, n: int, batch_size: int) -> tuple[jax.Array, jax.Array]:
    """One epoch: ceil(n / batch_size) batches of rows drawn uniformly with replacement
    [n_steps, batch_size], and one context/target key per step [n_steps]."""
    n_steps = -(-n // batch_size)
    k_idx, k_steps = jax.random.split(key)
    idx = jax.random.randint(k_idx, (n_steps, batch_size), 0, n)
    return idx, jax.random.split(k_steps, n_steps)


def make_step_fn(
    graphdef: nnx.GraphDef,
    tx: optax.GradientTransformation,
    max_context: int,
    n_targets: int,
    mesh: Mesh | None = None,
):
    """-> step(params, opt_state, rest, data, idx [B], key) -> (params, opt_state, loss): one
    optimiser step on demonstrations idx of data = {trajs [N, T, 7] standardised, gammas [N, G]},
    with the step's own context and targets drawn from `key`. With a mesh of several devices the
    batch is split over its "data" axis (params replicated; XLA all-reduces the gradients)."""

    def loss_fn(params, rest, batch):
        model = nnx.merge(graphdef, params, rest)
        mean, std = model(batch["obs"], batch["obs_mask"], batch["t_target"])
        return gaussian_nll(mean, std, batch["target"])

    grad_fn = jax.value_and_grad(loss_fn)

    def step(params, opt_state, rest, data, idx, key):
        batch = sample_batch(key, data["trajs"], data["gammas"], idx, max_context, n_targets)
        batch = constrain_batch(batch, mesh)
        loss, grads = grad_fn(params, rest, batch)
        return *apply_grads(tx, grads, opt_state, params), loss

    return step


def make_epoch_fn(
    graphdef: nnx.GraphDef,
    tx: optax.GradientTransformation,
    batch_size: int,
    max_context: int,
    n_targets: int,
    mesh: Mesh | None = None,
):
    """-> epoch(params, opt_state, rest, data, key) -> (params, opt_state, losses [n_steps]): the
    epoch of `random_batches` as one lax.scan over `step`. The caller jits (donating the state)."""
    step = make_step_fn(graphdef, tx, max_context, n_targets, mesh)

    def epoch(params, opt_state, rest, data, key):
        idx, keys = random_batches(key, data["trajs"].shape[0], batch_size)
        return scan_epoch(
            lambda p, o, i, k: step(p, o, rest, data, i, k), params, opt_state, (idx, keys)
        )

    return epoch
