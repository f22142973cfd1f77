"""Effect-network training: seeds side by side under vmap, two stages, early stopping."""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import nnx

from symjax.config import Config
from symjax.data.dataset import Dataset
from symjax.io import read_json, write_json
from symjax.sharding import make_mesh, replicate
from symjax.train.ckpt import saved_tree
from symjax.train.data import Norm, make_splits, model_inputs
from symjax.train.inference import VARIANTS, Trained, build_model, make_predict_fn
from symjax.train.losses import ALL_CHANNELS, FORCE_CONTACT
from symjax.train.shell import (
    Checkpoints,
    Epoch,
    Run,
    TrainingError,
    resolve_epoch_mode,
    resume,
    train_epochs,
)
from symjax.train.step import epoch_plan, make_epoch_fn, make_step_fn

BEST = ("best_params", "best_val", "since_best")  # the early-stopping part of the state
SEEDS = "seeds.json"  # the seeds a run was started with, beside its checkpoints


def stage_of(cfg: Config, variant: str, epoch: int) -> int:
    """1 or 2. The single-stage variant trains stage 2 (all bits, all channels) from the start."""
    return 1 if variant != "single_stage" and epoch < cfg.train.stage1_epochs else 2


def stage_masks(cfg: Config, stage: int) -> tuple[jax.Array, jax.Array]:
    """(action-bit mask [s_a], channel mask [7]) of a stage."""
    s_a, k = cfg.model.s_a, cfg.train.stage1_action_bits
    if stage == 1:
        return jnp.array([1.0] * k + [0.0] * (s_a - k)), jnp.array(FORCE_CONTACT)
    w = cfg.train.stage2_force_weight  # 1: ALL_CHANNELS
    return jnp.ones(s_a), jnp.array((1.0,) * 3 + (w,) * 4)  # position xyz; force xyz, contact


def stopped(cfg: Config, since_best: np.ndarray) -> bool:
    """Early stopping: every seed's stage-2 validation loss has not improved for
    cfg.train.patience epochs (never when patience is 0)."""
    p = cfg.train.patience
    return p > 0 and bool(np.all(np.asarray(since_best) >= p))


def make_epoch_runner(
    graphdef,
    tx,
    batch_size: int,
    n: int,
    mode: str,
    mesh=None,
    usage_weight: float = 0.0,
    train_objects: bool = True,
):
    """epoch(params, opt_state, rest, data, keys [S], action_mask, channel_mask) over S seeds at
    once; "scan": one jitted lax.scan; "loop": the same steps, each jitted, from Python. Same
    numbers. `mesh`: split each seed's minibatch over the devices (the seed axis stays whole)."""
    if mode == "scan":
        return jax.jit(
            jax.vmap(
                make_epoch_fn(graphdef, tx, batch_size, mesh, usage_weight, train_objects),
                in_axes=(0, 0, None, None, 0, None, None),
            ),
            donate_argnums=(0, 1),
        )
    plan = jax.jit(jax.vmap(lambda k: epoch_plan(k, n, batch_size)))
    one = jax.vmap(
        make_step_fn(graphdef, tx, mesh, usage_weight, train_objects),
        in_axes=(0, 0, None, None, 0, 0, None, None),
    )

    # step b of the epoch's plan is taken inside the jitted call: slicing the plan from Python
    # would dispatch two small ops per step
    @functools.partial(jax.jit, donate_argnums=(0, 1))
    def step(params, opt_state, rest, data, idx, step_keys, b, action_mask, channel_mask):
        return one(
            params, opt_state, rest, data, idx[:, b], step_keys[:, b], action_mask, channel_mask
        )

    def epoch(params, opt_state, rest, data, keys, action_mask, channel_mask):
        idx, step_keys = plan(keys)
        losses = []
        for b in range(idx.shape[1]):
            params, opt_state, loss = step(
                params, opt_state, rest, data, idx, step_keys, b, action_mask, channel_mask
            )
            losses.append(loss)
        return params, opt_state, jnp.stack(losses, axis=1)

    return epoch


def _stack(trees):
    return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)


def _check_seeds(out: Path, variant: str, seeds: tuple, ckpts, write: bool) -> None:
    """A run resumes with the seeds it was started with (out/seeds.json; for a run begun before
    that file, as many as its checkpoint holds): TrainingError naming both otherwise. Records
    the seeds of a run that starts here (when `write`)."""
    started = read_json(out / SEEDS)
    step = ckpts.latest()
    if started is None and step is not None:  # an older run: its seed count, from the checkpoint
        n = saved_tree(ckpts.dirs[0], step)["best_val"].shape[0]
        started = None if n == len(seeds) else n
    if started is None:
        if write and step is None:
            write_json(out / SEEDS, list(seeds))
        return
    if isinstance(started, int) or tuple(started) != seeds:
        was = f"{started} seeds" if isinstance(started, int) else f"seeds {tuple(started)}"
        flag = "" if isinstance(started, int) else f" (--train.seeds {' '.join(map(str, started))})"
        raise TrainingError(
            f"{out} ({variant}) was started with {was}, this call asks for seeds {seeds}: "
            f"resume it with its seeds{flag}, or train these seeds into another --out"
        )


def train_variant(
    cfg: Config,
    ds: Dataset,
    variant: str,
    out: Path,
    seeds=None,
    progress: bool = True,
    stop_after: int | None = None,
    load_only: bool = False,
) -> Trained:
    """Train `variant` for every seed side by side (vmap), resuming from out/ckpt/last if present.

    Writes out/metrics.jsonl (one line per epoch), out/norm.json, out/ckpt/{last,best}.
    stop_after: end after this many epochs in this call (tests of resumption). load_only: the run
    must be finished already (TrainingError otherwise): an evaluation loads, it never trains,
    and writes nothing into out.
    """
    if variant not in VARIANTS:
        raise TrainingError(f"unknown variant {variant!r}: choose one of {', '.join(VARIANTS)}")
    seeds = tuple(seeds or cfg.train.seeds)
    out = Path(out)
    splits = make_splits(ds, cfg.train.test_size, cfg.train.val_fraction, cfg.train.split_seed)
    norm = Norm.fit(ds.arrays["effects"][splits.train], ds.arrays["actions"][splits.train])
    if not load_only:  # a finished run wrote them when it trained; a load leaves it as it is
        out.mkdir(parents=True, exist_ok=True)
        write_json(out / "norm.json", norm.to_dict(), indent=None, sort_keys=False)
        split_rows = {k: v.tolist() for k, v in dataclasses.asdict(splits).items()}
        write_json(out / "splits.json", split_rows, indent=None, sort_keys=False)
    mesh = make_mesh(cfg.devices)  # one device: replicate and the constraints are no-ops
    train = replicate(jax.device_put(model_inputs(ds, splits.train, norm)), mesh)
    val = replicate(jax.device_put(model_inputs(ds, splits.val, norm)), mesh)

    models = [build_model(cfg, variant, s) for s in seeds]
    graphdef, _, rest = nnx.split(models[0], nnx.Param, ...)
    params = _stack([nnx.split(m, nnx.Param, ...)[1] for m in models])
    tx = optax.adam(cfg.train.lr)
    opt_state = jax.vmap(tx.init)(params)
    params, opt_state, rest = replicate((params, opt_state, rest), mesh)
    state = {
        "params": params,
        "opt_state": opt_state,
        "best_params": jax.tree.map(jnp.copy, params),  # params are donated each epoch
        "best_val": np.full(len(seeds), np.inf, np.float32),
        "since_best": np.zeros(len(seeds), np.int32),  # stage-2 epochs since each seed's best
    }
    run = Run(
        variant,
        out,
        cfg.train.epochs,
        cfg.train.checkpoint_every,
        (out / "ckpt" / "last", out / "ckpt" / "best"),
        seeds=seeds,
        progress=progress,
        stop_after=stop_after,
    )
    ckpts = Checkpoints(run)
    _check_seeds(out, variant, seeds, ckpts, write=not load_only)
    restored, start = resume(run, ckpts, state, optional=("since_best",))
    state = restored or state

    mode = resolve_epoch_mode(cfg.train.epoch_mode)
    weights = {1: cfg.train.usage_weight, 2: cfg.train.usage_weight * cfg.train.usage_stage2}
    runners = {}  # per (usage weight, object encoder trained), built when a stage first needs it

    def epoch_fn(stage, *args):
        key = (weights[stage], stage == 2 or cfg.train.stage1_objects)
        if key not in runners:
            runners[key] = make_epoch_runner(
                graphdef, tx, cfg.train.batch_size, len(splits.train), mode, mesh, *key
            )
        return runners[key](*args)

    predict = jax.jit(jax.vmap(make_predict_fn(graphdef), in_axes=(0, None, None, None)))
    full_mask = jnp.array(ALL_CHANNELS)
    base_keys = [jax.random.key(s) for s in seeds]

    def val_loss(p):
        pred, _, _ = predict(p, rest, val["depth"], val["actions"])
        return np.asarray(jnp.mean(jnp.square(pred - val["effects"]) * full_mask, axis=(1, 2, 3)))

    def body(state, epoch):
        stage = stage_of(cfg, variant, epoch)
        action_mask, channel_mask = stage_masks(cfg, stage)
        keys = jnp.stack([jax.random.fold_in(k, epoch) for k in base_keys])
        params, opt_state, losses = epoch_fn(
            stage, state["params"], state["opt_state"], rest, train, keys, action_mask,
            channel_mask,
        )  # fmt: skip
        losses = np.asarray(losses)
        vl = val_loss(params)
        best_params, best_val, since_best = (state[k] for k in BEST)
        if stage == 2:
            better = vl < best_val
            best_val = np.where(better, vl, best_val)
            since_best = np.where(better, 0, since_best + 1).astype(np.int32)
            best_params = jax.tree.map(
                lambda b, p: jnp.where(better.reshape((-1,) + (1,) * (p.ndim - 1)), p, b),
                best_params,
                params,
            )
        state = {
            "params": params,
            "opt_state": opt_state,
            "best_params": best_params,
            "best_val": best_val,
            "since_best": since_best,
        }
        return state, Epoch(
            losses,
            {"val_loss": vl},
            {"stage": stage, "train_loss": losses.mean(axis=1), "val_loss": vl},
            {"stage": stage, "loss": f"{losses.mean():.4f}", "val": f"{vl.mean():.4f}"},
            stopped(cfg, since_best),
        )

    state = train_epochs(
        run,
        ckpts,
        state,
        start,
        body,
        extra=lambda state: ({"params": state["best_params"]},),
        finished=stopped(cfg, state["since_best"]),  # a resumed run that stopped early
        load_only=load_only,
    )
    best_val = state["best_val"]
    return Trained(
        cfg,
        variant,
        seeds,
        graphdef,
        state["best_params"] if np.isfinite(best_val).all() else state["params"],
        rest,
        norm,
        splits,
        np.asarray(best_val),
    )
