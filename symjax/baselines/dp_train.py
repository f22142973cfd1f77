"""Diffusion Policy training: epsilon-prediction loss on windows, jitted AdamW + EMA step, loop.

Reference optimisation (train_diffusion_unet_hybrid_workspace.yaml): AdamW lr 1e-4, betas
(0.95, 0.999), weight decay 1e-6, cosine schedule after a linear warmup, batch 64, EMA of the
weights with power 0.75 used for sampling, random crops of the image in training and the centre
crop for validation and sampling. The split is the effect network's (`make_splits` with
cfg.train's test size, validation fraction and split seed): DP trains on the windows of the same
training rows and is validated on windows of the validation rows.
"""

from __future__ import annotations

import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import nnx

from symjax.baselines.dp_policy import DPNorm, Policy, check_dataset, dp_arrays
from symjax.baselines.dp_schedule import add_noise, alphas_cumprod, ema_decay, ema_update
from symjax.baselines.dp_windows import gather_windows, lowdim_size, window_indices
from symjax.config import Config, DiffusionConfig, with_defaults
from symjax.data.dataset import Dataset
from symjax.io import read_json, write_json
from symjax.models.crop import crop_depth
from symjax.models.diffusion import DiffusionPolicyNet
from symjax.train.data import make_splits
from symjax.train.shell import Checkpoints, Epoch, Run, TrainingError, resume, train_epochs


def denoise_loss(
    model, batch: dict, key: jax.Array, acp: jax.Array, crop: int, train: bool = True
) -> jax.Array:
    """MSE between the noise and its prediction at uniform random diffusion steps.
    batch: depth [B, 64, 64] (standardised; absent for a low-dim policy), lowdim [B, L], actions
    [B, H, 7] in [-1, 1]. The image is cropped to crop x crop: at a random place when `train`,
    else at the centre."""
    x0 = batch["actions"]
    k_noise, k_t, k_crop = jax.random.split(key, 3)
    depth = crop_depth(k_crop, batch["depth"], crop, train) if model.uses_image else None
    noise = jax.random.normal(k_noise, x0.shape, x0.dtype)
    t = jax.random.randint(k_t, (x0.shape[0],), 0, acp.shape[0])
    cond = model.condition(depth, batch["lowdim"])
    pred = model(add_noise(acp, x0, noise, t), t, cond)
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


def window_plan(key: jax.Array, n_windows: int, steps: int, batch: int):
    """Window ids [steps, batch] (permutations of 0..n_windows-1 laid end to end: no window
    repeats before every other has come) and one key per step [steps]."""
    reps = math.ceil(steps * batch / n_windows)
    k_perm, k_steps = jax.random.split(key)
    perms = [jax.random.permutation(jax.random.fold_in(k_perm, i), n_windows) for i in range(reps)]
    ids = jnp.concatenate(perms)[: steps * batch]
    return ids.reshape(steps, batch), jax.random.split(k_steps, steps)


def make_train_step(graphdef, tx, c: DiffusionConfig, T: int):
    """-> step(state, rest, data, ids, key) -> (state, loss); state = {params, opt_state, ema,
    step}. One AdamW step on the windows ids [B] (row * T + start) of the device-resident
    normalised arrays `data` (dp_arrays), then the EMA update."""
    acp = jnp.asarray(alphas_cumprod(c.train_steps))
    obs_idx, act_idx = (jnp.asarray(x) for x in window_indices(T, c.n_obs_steps, c.horizon))

    def loss_fn(params, rest, batch, key):
        return denoise_loss(nnx.merge(graphdef, params, rest), batch, key, acp, c.crop_size)

    grad_fn = jax.value_and_grad(loss_fn)

    def step(state, rest, data, ids, key):
        batch = gather_windows(data, ids // T, ids % T, obs_idx, act_idx, jnp)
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


def make_eval_fn(graphdef, c: DiffusionConfig, T: int):
    """-> val_loss(params, rest, data, ids [n, B], key): the mean denoising loss (centre crop)
    over the validation windows, B at a time, the same noise for every call with the same key."""
    acp = jnp.asarray(alphas_cumprod(c.train_steps))
    obs_idx, act_idx = (jnp.asarray(x) for x in window_indices(T, c.n_obs_steps, c.horizon))

    def val_loss(params, rest, data, ids, key):
        model = nnx.merge(graphdef, params, rest)

        def one(inp):
            i, chunk = inp
            batch = gather_windows(data, chunk // T, chunk % T, obs_idx, act_idx, jnp)
            k = jax.random.fold_in(key, i)
            return denoise_loss(model, batch, k, acp, c.crop_size, train=False)

        return jnp.mean(jax.lax.map(one, (jnp.arange(ids.shape[0]), ids)))

    return val_loss


def val_ids(n_windows: int, c: DiffusionConfig) -> np.ndarray:
    """The fixed validation draw: min(val_windows, n_windows) windows rounded down to whole
    batches (at least one, smaller when there are fewer windows) -> ids [n, B]."""
    ids = np.random.default_rng(c.seed + 1).permutation(n_windows)[: max(c.val_windows, 1)]
    B = min(c.batch_size, len(ids))
    return ids[: len(ids) // B * B].reshape(-1, B).astype(np.int32)


def steps_per_epoch(c: DiffusionConfig, n_windows: int) -> int:
    return c.steps_per_epoch or max(n_windows // c.batch_size, 1)


def build_net(cfg: Config) -> DiffusionPolicyNet:
    """The network with initial weights drawn from cfg.dp.seed by XLA's RngBitGenerator ("rbg"):
    on a CPU each parameter shape's draw compiles in a fifth of threefry's time (tens of shapes:
    ~15 s less per run). Its bits may differ between backends, so the same seed can start a GPU
    run from other initial weights than a CPU run."""
    key = jax.random.key(cfg.dp.seed, impl="rbg")
    return DiffusionPolicyNet(cfg.dp, lowdim_size(cfg.dp.n_obs_steps), nnx.Rngs(key))


def param_counts(params) -> dict[str, int]:
    """Parameters of a DiffusionPolicyNet state by part: encoder (ResNet, keypoints, linear; 0
    for a low-dim policy), unet and total."""
    count = lambda tree: int(sum(np.prod(x.shape) for x in jax.tree.leaves(tree)))  # noqa: E731
    enc, unet = count(params["encoder"]) if "encoder" in params else 0, count(params["unet"])
    return {"encoder": enc, "unet": unet, "total": enc + unet}


def _check_resumable(out: Path, cfg: Config) -> None:
    f = out / "config.json"
    if f.exists() and (out / "ckpt").exists():
        old = read_json(f).get("dp")
        if old is not None and with_defaults({"dp": old})["dp"] != cfg.to_dict()["dp"]:
            raise TrainingError(
                f"{out}: holds a diffusion policy trained with another dp config; "
                "use a new --out or delete it"
            )


def train_dp(
    cfg: Config, ds: Dataset, out: str | Path, progress: bool = True, stop_after: int | None = None
) -> Policy:
    """Train (or resume, or load when finished) the Diffusion Policy on the training split.

    Writes out/config.json, out/norm.json, out/metrics.jsonl (one line per epoch: optimisation
    step, mean train loss, validation loss of the weights and of their EMA, lr), out/ckpt
    (orbax: params, opt_state, ema, step, epoch). stop_after: end after this many epochs in this
    call (tests of resumption)."""
    c = cfg.dp
    check_dataset(ds)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _check_resumable(out, cfg)
    splits = make_splits(ds, cfg.train.test_size, cfg.train.val_fraction, cfg.train.split_seed)
    norm = DPNorm.fit(ds, splits.train)
    write_json(out / "norm.json", norm.to_dict(), indent=None, sort_keys=False)
    write_json(out / "config.json", cfg.to_dict(), sort_keys=False)
    image = c.obs == "image"  # a low-dim policy never sees the depth images
    train = jax.device_put(dp_arrays(ds, splits.train, norm, image))
    val_data = jax.device_put(dp_arrays(ds, splits.val, norm, image))
    n, T = train["actions"].shape[:2]
    n_steps = steps_per_epoch(c, n * T)
    vids = jnp.asarray(val_ids(val_data["actions"].shape[0] * T, c))

    tx, lr = make_optimizer(c, c.epochs * n_steps), lr_schedule(c, c.epochs * n_steps)
    run = Run(
        "diffusion policy",
        out,
        c.epochs,
        c.checkpoint_every,
        (out / "ckpt",),
        progress=progress,
        stop_after=stop_after,
    )
    ckpts = Checkpoints(run)
    if ckpts.latest() is not None:  # restore into an abstract model: no initialisation
        graphdef, params, rest = nnx.split(nnx.eval_shape(lambda: build_net(cfg)), nnx.Param, ...)
        template = {
            "params": params,
            "opt_state": jax.eval_shape(tx.init, params),
            "ema": params,
            "step": jax.ShapeDtypeStruct((), jnp.int32),
        }
    else:
        graphdef, params, rest = nnx.split(build_net(cfg), nnx.Param, ...)
        template = {
            "params": params,
            "opt_state": tx.init(params),
            "ema": jax.tree.map(jnp.copy, params),
            "step": jnp.zeros((), jnp.int32),
        }
    state, start = resume(run, ckpts, template)
    state = state or template

    step = jax.jit(make_train_step(graphdef, tx, c, T), donate_argnums=(0,))
    val_loss = jax.jit(make_eval_fn(graphdef, c, T))
    plan = jax.jit(lambda k: window_plan(k, n * T, n_steps, c.batch_size))
    base_key, val_key = jax.random.key(c.seed), jax.random.key(c.seed + 1)

    def body(state, epoch):
        ids, keys = plan(jax.random.fold_in(base_key, epoch))
        losses = []
        for b in range(n_steps):
            state, loss = step(state, rest, train, ids[b], keys[b])
            losses.append(loss)
        losses = np.asarray(jnp.stack(losses))
        val = {
            "val_loss": float(val_loss(state["params"], rest, val_data, vids, val_key)),
            "val_loss_ema": float(val_loss(state["ema"], rest, val_data, vids, val_key)),
        }
        row = {
            "step": (epoch + 1) * n_steps,
            "train_loss": float(losses.mean()),
            **val,
            "lr": float(lr((epoch + 1) * n_steps)),
        }
        postfix = {"loss": f"{row['train_loss']:.4f}", "val": f"{row['val_loss_ema']:.4f}"}
        return state, Epoch(losses, val, row, postfix)

    state = train_epochs(run, ckpts, state, start, body)
    return Policy(graphdef, state["ema"], rest, norm, c)
