"""The pure training core: one epoch of minibatch Adam steps as a lax.scan, and the optimiser
update and scanned epoch that the CNMP's step (cnmp_step.py) shares."""

from __future__ import annotations

import jax
import optax
from flax import nnx
from jax.sharding import Mesh

from symjax.sharding import constrain_batch
from symjax.train.losses import code_usage_entropy, effect_loss


def apply_grads(tx: optax.GradientTransformation, grads, opt_state, params):
    """One optimiser update -> (params, opt_state)."""
    updates, opt_state = tx.update(grads, opt_state, params)
    return optax.apply_updates(params, updates), opt_state


def scan_epoch(step, params, opt_state, xs):
    """An epoch as one lax.scan of step(params, opt_state, *x) -> (params, opt_state, loss) over
    the per-step inputs xs (leading axis = step) -> (params, opt_state, losses [n_steps])."""

    def body(carry, x):
        params, opt_state, loss = step(*carry, *x)
        return (params, opt_state), loss

    (params, opt_state), losses = jax.lax.scan(body, (params, opt_state), xs)
    return params, opt_state, losses


def epoch_plan(key: jax.Array, n: int, batch_size: int) -> tuple[jax.Array, jax.Array]:
    """Minibatch row indices [n_batches, batch_size] (a permutation, last partial batch dropped)
    and one Gumbel key per step [n_batches], both from the epoch key."""
    n_batches = max(n // batch_size, 1)
    k_perm, k_steps = jax.random.split(key)
    perm = jax.random.permutation(k_perm, n)[: n_batches * batch_size]
    return perm.reshape(n_batches, -1), jax.random.split(k_steps, n_batches)


def make_step_fn(
    graphdef: nnx.GraphDef,
    tx: optax.GradientTransformation,
    mesh: Mesh | None = None,
    usage_weight: float = 0.0,
    train_objects: bool = True,
):
    """-> step(params, opt_state, rest, data, idx, key, action_mask, channel_mask)
    -> (params, opt_state, loss): one Adam step on rows idx of the device-resident `data`
    (depth [N, 64, 64], actions [N, T, 7], effects [N, T, 7], standardised). With a mesh of
    several devices the minibatch is split over its "data" axis; params stay replicated, so XLA
    sums the per-device gradients (an all-reduce) into the same mean-loss gradient.

    usage_weight > 0 subtracts that multiple of the code-usage entropy of both bottlenecks (the
    action bits the stage uses only) from the loss: a bottleneck that puts every sample on a few
    codes pays for it. The returned loss is the effect loss alone.

    train_objects False: no gradient reaches the object encoder (its logits are held constant),
    so Adam leaves it where it is."""

    def loss_fn(params, rest, batch, key, action_mask, channel_mask):
        model = nnx.merge(graphdef, params, rest)
        logits = model.logits(batch["depth"], batch["actions"])
        if not train_objects:
            logits = (jax.lax.stop_gradient(logits[0]), logits[1])
        z_o, z_a = model.symbols(batch["depth"], batch["actions"], key, logits)
        pred = model.decode(z_o, z_a, action_mask)
        loss = effect_loss(pred, batch["effects"], channel_mask)
        if not usage_weight:
            return loss, loss
        usage = code_usage_entropy(logits[0]) + code_usage_entropy(logits[1], action_mask)
        return loss - usage_weight * usage, loss

    grad_fn = jax.value_and_grad(loss_fn, has_aux=True)

    def step(params, opt_state, rest, data, idx, key, action_mask, channel_mask):
        batch = constrain_batch(jax.tree.map(lambda a: a[idx], data), mesh)
        (_, loss), grads = grad_fn(params, rest, batch, key, action_mask, channel_mask)
        return *apply_grads(tx, grads, opt_state, params), loss

    return step


def make_epoch_fn(
    graphdef: nnx.GraphDef,
    tx: optax.GradientTransformation,
    batch_size: int,
    mesh: Mesh | None = None,
    usage_weight: float = 0.0,
    train_objects: bool = True,
):
    """-> epoch(params, opt_state, rest, data, key, action_mask, channel_mask)
    -> (params, opt_state, losses [n_batches]): the whole epoch as one lax.scan over `step`.
    The caller jits (donating params and opt_state) and vmaps over seeds."""
    step = make_step_fn(graphdef, tx, mesh, usage_weight, train_objects)

    def epoch(params, opt_state, rest, data, key, action_mask, channel_mask):
        idx, keys = epoch_plan(key, data["effects"].shape[0], batch_size)
        return scan_epoch(
            lambda p, o, i, k: step(p, o, rest, data, i, k, action_mask, channel_mask),
            params,
            opt_state,
            (idx, keys),
        )

    return epoch
