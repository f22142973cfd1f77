"""CNMP training (an epoch body run by train/shell.py) and the controller's trajectory error."""

from __future__ import annotations

import functools
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import nnx

from symjax.config import Config
from symjax.io import write_json
from symjax.models.cnmp import CNMP, N_JOINTS
from symjax.sharding import make_mesh, replicate
from symjax.train.cnmp_step import make_epoch_fn, make_step_fn, random_batches
from symjax.train.inference import Controller, TrajNorm
from symjax.train.shell import (
    Checkpoints,
    Epoch,
    Run,
    TrainingError,
    resolve_epoch_mode,
    resume,
    train_epochs,
)

ARM = slice(0, 6)  # the UR10e joints (rad); index 6 is the gripper opening (m)


def trajectory_error_rad(
    controller: Controller, actions_raw: np.ndarray, gammas: np.ndarray, theta0_raw: np.ndarray
) -> float:
    """Mean absolute error (rad) over demonstrations, time and the 6 arm joints of the trajectories
    generated from (gamma, theta0_raw [7] or [N, 7]) against the recorded ones [N, T, 7]. Pass the
    start pose that execution uses (HOME_CTRL): that is the condition the controller acts under."""
    actions_raw = np.asarray(actions_raw, np.float32)
    theta0 = np.broadcast_to(np.asarray(theta0_raw, np.float32), actions_raw[:, 0].shape)
    pred, _ = controller.generate(np.asarray(gammas, np.float32), theta0)
    return float(np.mean(np.abs(pred[..., ARM] - actions_raw[..., ARM])))


def _epoch_runner(graphdef, tx, cfg: Config, n: int, mode: str, mesh=None):
    """epoch(params, opt_state, rest, data, key) -> (params, opt_state, losses [n_steps]);
    "scan": one jitted lax.scan; "loop": the same steps, each jitted, from Python. `mesh`: split
    each minibatch over the devices."""
    c = cfg.cnmp
    if mode == "scan":
        return jax.jit(
            make_epoch_fn(graphdef, tx, c.batch_size, c.max_context, c.n_targets, mesh),
            donate_argnums=(0, 1),
        )
    plan = jax.jit(lambda k: random_batches(k, n, c.batch_size))
    one = make_step_fn(graphdef, tx, c.max_context, c.n_targets, mesh)

    @functools.partial(jax.jit, donate_argnums=(0, 1))
    def step(params, opt_state, rest, data, idx, keys, b):  # step b of the plan, sliced inside
        return one(params, opt_state, rest, data, idx[b], keys[b])

    def epoch(params, opt_state, rest, data, key):
        idx, keys = plan(key)
        losses = []
        for b in range(idx.shape[0]):
            params, opt_state, loss = step(params, opt_state, rest, data, idx, keys, b)
            losses.append(loss)
        return params, opt_state, jnp.stack(losses)

    return epoch


def train_cnmp(
    cfg: Config,
    actions: np.ndarray,
    gammas: np.ndarray,
    out: Path,
    progress: bool = True,
    stop_after: int | None = None,
) -> Controller:
    """Train the CNMP on demonstrations actions [N, T, 7] (raw) with task parameters
    gammas [N, s_a + s_o + 3], resuming from out/ckpt/last if present.

    Writes out/norm.json, out/config.json, out/metrics.jsonl (one line per epoch), out/ckpt/last.
    stop_after: end after this many epochs in this call (tests of resumption).
    """
    c = cfg.cnmp
    actions, gammas = np.asarray(actions, np.float32), np.asarray(gammas, np.float32)
    G = cfg.model.s_a + cfg.model.s_o + 3
    if actions.ndim != 3 or actions.shape[-1] != N_JOINTS:
        raise TrainingError(f"cnmp: actions must be [N, T, {N_JOINTS}], got {actions.shape}")
    if gammas.shape != (actions.shape[0], G):
        raise TrainingError(
            f"cnmp: gammas must be [N={actions.shape[0]}, s_a + s_o + 3 = {G}], got {gammas.shape}"
        )
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    norm = TrajNorm.fit(actions)
    write_json(out / "norm.json", norm.to_dict(), indent=None, sort_keys=False)
    write_json(out / "config.json", cfg.to_dict(), sort_keys=False)
    mesh = make_mesh(cfg.devices)  # one device: replicate and the constraints are no-ops
    data = replicate(jax.device_put({"trajs": norm.standardise(actions), "gammas": gammas}), mesh)
    n, T = actions.shape[:2]

    graphdef, params, rest = nnx.split(CNMP(G, c, nnx.Rngs(c.seed)), nnx.Param, ...)
    tx = optax.adamw(c.lr, weight_decay=c.weight_decay) if c.weight_decay else optax.adam(c.lr)
    opt_state = tx.init(params)
    params, opt_state, rest = replicate((params, opt_state, rest), mesh)
    state = {"params": params, "opt_state": opt_state}
    run = Run(
        "cnmp",
        out,
        c.epochs,
        c.checkpoint_every,
        (out / "ckpt" / "last",),
        progress=progress,
        stop_after=stop_after,
    )
    ckpts = Checkpoints(run)
    restored, start = resume(run, ckpts, state)
    state = restored or state

    epoch_fn = _epoch_runner(graphdef, tx, cfg, n, resolve_epoch_mode(cfg.train.epoch_mode), mesh)
    base_key = jax.random.key(c.seed)

    def body(state, epoch):
        params, opt_state, losses = epoch_fn(
            state["params"], state["opt_state"], rest, data, jax.random.fold_in(base_key, epoch)
        )
        losses = np.asarray(losses)
        return {"params": params, "opt_state": opt_state}, Epoch(
            losses, row={"train_nll": float(losses.mean())}, postfix={"nll": f"{losses.mean():.4f}"}
        )

    params = train_epochs(run, ckpts, state, start, body)["params"]
    return Controller(graphdef, params, rest, norm, T, cfg.model.s_o, cfg.model.s_a)
