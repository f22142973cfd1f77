"""CNMP (Seker et al., RSS 2019): joint trajectories conditioned on gamma = [z_a, z_o, p_0]."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax
from flax import nnx
from jax.sharding import Mesh

from symjax.config import CnmpConfig
from symjax.sharding import constrain_batch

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
        updates, opt_state = tx.update(grads, opt_state, params)
        return optax.apply_updates(params, updates), opt_state, loss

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

        def body(carry, xs):
            params, opt_state, loss = step(*carry, rest, data, *xs)
            return (params, opt_state), loss

        (params, opt_state), losses = jax.lax.scan(body, (params, opt_state), (idx, keys))
        return params, opt_state, losses

    return epoch
