"""Diffusion Policy training: epsilon-prediction loss, jitted AdamW + EMA step, resumable loop.

Reference optimisation (train_diffusion_unet_hybrid_workspace.yaml): AdamW lr 1e-4, betas
(0.95, 0.999), weight decay 1e-6, cosine schedule after a linear warmup, batch 64, EMA of the
weights with power 0.75 used for sampling. The split is the effect network's (`make_splits` with
cfg.train's test size, validation fraction and split seed): DP trains on the same training rows.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax
import orbax.checkpoint as ocp
from flax import nnx
from tqdm.auto import tqdm

from symjax.baselines.dp_policy import DPNorm, Policy, check_dataset, dp_inputs
from symjax.baselines.dp_schedule import add_noise, alphas_cumprod, ema_decay, ema_update
from symjax.config import Config, DiffusionConfig
from symjax.data.dataset import Dataset
from symjax.models.diffusion import DiffusionPolicyNet
from symjax.train.ckpt import restore
from symjax.train.data import make_splits
from symjax.train.loop import TrainingError
from symjax.train.shell import truncate_metrics
from symjax.train.step import epoch_plan


def denoise_loss(model, batch: dict, key: jax.Array, acp: jax.Array) -> jax.Array:
    """MSE between the noise and its prediction at uniform random diffusion steps.
    batch: depth [B, 64, 64], actions [B, T, 7] in [-1, 1], lowdim [B, 6]."""
    x0 = batch["actions"]
    k_noise, k_t = jax.random.split(key)
    noise = jax.random.normal(k_noise, x0.shape, x0.dtype)
    t = jax.random.randint(k_t, (x0.shape[0],), 0, acp.shape[0])
    pred = model(add_noise(acp, x0, noise, t), t, batch["depth"], batch["lowdim"])
    return jnp.mean(jnp.square(pred - noise))


def lr_schedule(c: DiffusionConfig, total_steps: int) -> optax.Schedule:
    """Linear warmup over c.warmup_steps, then cosine decay to 0 at total_steps."""
    warmup = min(c.warmup_steps, max(total_steps - 1, 0))
    return optax.warmup_cosine_decay_schedule(
        0.0, c.lr, warmup, max(total_steps, warmup + 1), end_value=0.0
    )


def make_optimizer(c: DiffusionConfig, total_steps: int) -> optax.GradientTransformation:
    return optax.adamw(
        lr_schedule(c, total_steps),
        b1=c.betas[0],
        b2=c.betas[1],
        eps=1e-8,
        weight_decay=c.weight_decay,
    )


def make_train_step(graphdef, tx, c: DiffusionConfig):
    """-> step(state, rest, data, idx, key) -> (state, loss); state = {params, opt_state, ema,
    step}. One AdamW step on rows idx of the device-resident data, then the EMA update."""
    acp = jnp.asarray(alphas_cumprod(c.train_steps))

    def loss_fn(params, rest, batch, key):
        return denoise_loss(nnx.merge(graphdef, params, rest), batch, key, acp)

    grad_fn = jax.value_and_grad(loss_fn)

    def step(state, rest, data, idx, key):
        batch = jax.tree.map(lambda a: a[idx], data)
        loss, grads = grad_fn(state["params"], rest, batch, key)
        updates, opt_state = tx.update(grads, state["opt_state"], state["params"])
        params = optax.apply_updates(state["params"], updates)
        decay = ema_decay(state["step"], c.ema_power, c.ema_max)
        ema = ema_update(state["ema"], params, decay)
        return {
            "params": params,
            "opt_state": opt_state,
            "ema": ema,
            "step": state["step"] + 1,
        }, loss

    return step


def make_eval_fn(graphdef, c: DiffusionConfig):
    """-> val_loss(params, rest, data, key): the denoising loss of all rows at once."""
    acp = jnp.asarray(alphas_cumprod(c.train_steps))
    return lambda params, rest, data, key: denoise_loss(
        nnx.merge(graphdef, params, rest), data, key, acp
    )


def build_net(cfg: Config) -> DiffusionPolicyNet:
    return DiffusionPolicyNet(cfg.dp, cfg.sim.depth_size, 6, nnx.Rngs(cfg.dp.seed))


def _check_resumable(out: Path, cfg: Config) -> None:
    f = out / "config.json"
    if f.exists() and (out / "ckpt").exists():
        old = json.loads(f.read_text()).get("dp")
        if old is not None and old != cfg.to_dict()["dp"]:
            raise TrainingError(
                f"{out}: holds a diffusion policy trained with another dp config; "
                "use a new --out or delete it"
            )


def train_dp(
    cfg: Config, ds: Dataset, out: str | Path, progress: bool = True, stop_after: int | None = None
) -> Policy:
    """Train (or resume, or load when finished) the Diffusion Policy on the training split.

    Writes out/config.json, out/norm.json, out/metrics.jsonl (one line per epoch: train and
    validation denoising loss, lr), out/ckpt (orbax: params, opt_state, ema, step, epoch).
    stop_after: end after this many epochs in this call (tests of resumption)."""
    c = cfg.dp
    check_dataset(ds)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _check_resumable(out, cfg)
    splits = make_splits(ds, cfg.train.test_size, cfg.train.val_fraction, cfg.train.split_seed)
    norm = DPNorm.fit(ds, splits.train)
    (out / "norm.json").write_text(json.dumps(norm.to_dict()))
    (out / "config.json").write_text(json.dumps(cfg.to_dict(), indent=1))
    train = jax.device_put(dp_inputs(ds, splits.train, norm))
    val = jax.device_put(dp_inputs(ds, splits.val, norm))
    n, T = train["actions"].shape[:2]
    n_batches = max(n // c.batch_size, 1)

    tx, lr = make_optimizer(c, c.epochs * n_batches), lr_schedule(c, c.epochs * n_batches)
    mgr = ocp.CheckpointManager(
        (out / "ckpt").resolve(), options=ocp.CheckpointManagerOptions(max_to_keep=1)
    )
    start = 0
    if mgr.latest_step() is not None:  # restore into an abstract model: no initialisation
        graphdef, params, rest = nnx.split(nnx.eval_shape(lambda: build_net(cfg)), nnx.Param, ...)
        template = {
            "params": params,
            "opt_state": jax.eval_shape(tx.init, params),
            "ema": params,
            "step": jax.ShapeDtypeStruct((), jnp.int32),
            "epoch": 0,
        }
        state = restore(mgr, mgr.latest_step(), template)
        start = int(state.pop("epoch"))
    else:
        graphdef, params, rest = nnx.split(build_net(cfg), nnx.Param, ...)
        state = {
            "params": params,
            "opt_state": tx.init(params),
            "ema": jax.tree.map(jnp.copy, params),
            "step": jnp.zeros((), jnp.int32),
        }
    truncate_metrics(out / "metrics.jsonl", start)

    def save(epoch):
        mgr.save(epoch, args=ocp.args.StandardSave({**state, "epoch": epoch}))
        mgr.wait_until_finished()

    step = jax.jit(make_train_step(graphdef, tx, c), donate_argnums=(0,))
    val_loss = jax.jit(make_eval_fn(graphdef, c))
    plan = jax.jit(lambda k: epoch_plan(k, n, c.batch_size))
    base_key = jax.random.key(c.seed)
    end = c.epochs if stop_after is None else min(c.epochs, start + stop_after)
    bar = tqdm(
        range(start, end),
        initial=start,
        total=c.epochs,
        disable=not progress,
        desc="train diffusion policy",
        unit="epoch",
    )
    with (out / "metrics.jsonl").open("a") as log:
        for epoch in bar:
            t0 = time.perf_counter()
            idx, keys = plan(jax.random.fold_in(base_key, epoch))
            losses = []
            for b in range(idx.shape[0]):
                state, loss = step(state, rest, train, idx[b], keys[b])
                losses.append(loss)
            losses = np.asarray(jnp.stack(losses))
            if not np.isfinite(losses).all():
                raise TrainingError(
                    f"diffusion policy: NaN/inf loss at epoch {epoch}; the last good checkpoint "
                    f"in {out / 'ckpt'} is kept"
                )
            v = float(val_loss(state["ema"], rest, val, jax.random.key(1)))
            row = {
                "epoch": epoch + 1,
                "seconds": time.perf_counter() - t0,
                "train_loss": float(losses.mean()),
                "val_loss_ema": v,
                "lr": float(lr((epoch + 1) * n_batches)),
            }
            log.write(json.dumps(row) + "\n")
            log.flush()
            bar.set_postfix(loss=f"{row['train_loss']:.4f}", val=f"{v:.4f}")
            if (epoch + 1) % c.checkpoint_every == 0 or epoch + 1 == end:
                save(epoch + 1)
    bar.close()
    return Policy(graphdef, state["ema"], rest, norm, c, T)
