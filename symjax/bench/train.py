"""`symjax bench train`: the jitted train steps of the effect network and the CNMP, as the loops
run them, at the paper's batch sizes on synthetic inputs of the real shapes."""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from symjax.config import Config, get_config


def random_init(make, seeds: int | None = None):
    """(graphdef, params, rest) with the structure and shapes of make(key) (traced, not run) and
    random normal values (x 0.05), params stacked over `seeds` (None: one model, unstacked). The
    speed of a step does not depend on the values; eager init compiles every initialiser apart,
    which takes longer than the benchmark."""
    import jax
    from flax import nnx

    graphdef, params, rest = nnx.split(
        nnx.eval_shape(lambda: make(jax.random.key(0))), nnx.Param, ...
    )
    rng = np.random.default_rng(0)
    lead = () if seeds is None else (seeds,)

    def fill(x, lead=()):
        return jax.numpy.asarray(0.05 * rng.normal(size=lead + x.shape), x.dtype)

    return graphdef, jax.tree.map(lambda x: fill(x, lead), params), jax.tree.map(fill, rest)


def _time_epochs(run_epoch, reps: int) -> tuple[float, float]:
    """(first epoch s, median of the next `reps` epochs s); run_epoch() blocks until ready."""
    t0 = time.perf_counter()
    run_epoch()
    first = time.perf_counter() - t0
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        run_epoch()
        times.append(time.perf_counter() - t0)
    return first, float(np.median(times))


def _rates(first: float, dt: float, steps: int, batch: int, models: int, mode: str) -> dict:
    return {
        "steps_per_s": steps / dt,
        "samples_per_s": models * batch * steps / dt,
        "samples_per_s_per_model": batch * steps / dt,
        "batch": batch,
        "models": models,
        "steps_per_epoch": steps,
        "epoch_s": dt,
        "compile_s": max(first - dt, 0.0),
        "epoch_mode": mode,
    }


def bench_effect_step(cfg: Config, batch: int, seeds: int, steps: int, reps: int) -> dict:
    """Epochs of `steps` stage-2 steps of `seeds` effect networks side by side (the loop's vmap)
    through `train.loop.make_epoch_runner` (scan or per-step jit, as training picks)."""
    import jax
    import jax.numpy as jnp
    import optax

    from symjax.train.loop import build_model, make_epoch_runner, resolve_epoch_mode, stage_masks

    n, T, S = steps * batch, cfg.sim.T, cfg.sim.depth_size
    rng = np.random.default_rng(0)
    data = jax.device_put(
        {
            "depth": rng.uniform(0.4, 0.5, (n, S, S)).astype(np.float32),
            "actions": rng.normal(size=(n, T, 7)).astype(np.float32),
            "effects": rng.normal(size=(n, T, 7)).astype(np.float32),
        }
    )
    graphdef, params, rest = random_init(lambda key: build_model(cfg, "ours", key), seeds)
    tx = optax.adam(cfg.train.lr)
    state = {"params": params, "opt": jax.vmap(tx.init)(params)}
    mode = resolve_epoch_mode(cfg.train.epoch_mode)
    epoch = make_epoch_runner(graphdef, tx, batch, n, mode)
    action_mask, channel_mask = stage_masks(cfg, 2)
    keys = jnp.stack([jax.random.key(s) for s in range(seeds)])

    def run():
        p, o, losses = epoch(
            state["params"], state["opt"], rest, data, keys, action_mask, channel_mask
        )
        jax.block_until_ready((p, o, losses))
        state.update(params=p, opt=o)

    first, dt = _time_epochs(run, reps)
    return _rates(first, dt, steps, batch, seeds, mode)


def bench_cnmp_step(cfg: Config, batch: int, steps: int, reps: int) -> dict:
    """Epochs of `steps` CNMP steps through `train.cnmp_loop._epoch_runner` (as `train_cnmp`)."""
    import jax
    import optax
    from flax import nnx

    from symjax.models.cnmp import CNMP, N_JOINTS
    from symjax.train.cnmp_loop import _epoch_runner
    from symjax.train.loop import resolve_epoch_mode

    cfg = dataclasses.replace(cfg, cnmp=dataclasses.replace(cfg.cnmp, batch_size=batch))
    n, T, G = steps * batch, cfg.sim.T, cfg.model.s_a + cfg.model.s_o + 3
    rng = np.random.default_rng(0)
    data = jax.device_put(
        {
            "trajs": rng.normal(size=(n, T, N_JOINTS)).astype(np.float32),
            "gammas": rng.integers(0, 2, (n, G)).astype(np.float32),
        }
    )
    graphdef, params, rest = random_init(lambda key: CNMP(G, cfg.cnmp, nnx.Rngs(key)), None)
    tx = optax.adam(cfg.cnmp.lr)
    state = {"params": params, "opt": tx.init(params), "epoch": 0}
    mode = resolve_epoch_mode(cfg.train.epoch_mode)
    epoch = _epoch_runner(graphdef, tx, cfg, n, mode)

    def run():
        key = jax.random.fold_in(jax.random.key(0), state["epoch"])
        p, o, losses = epoch(state["params"], state["opt"], rest, data, key)
        jax.block_until_ready((p, o, losses))
        state.update(params=p, opt=o, epoch=state["epoch"] + 1)

    first, dt = _time_epochs(run, reps)
    return _rates(first, dt, steps, batch, 1, mode)


def bench_train(
    cfg: Config,
    effect_steps: int = 3,
    cnmp_steps: int = 20,
    reps: int = 2,
    batch: int | None = None,
    seeds: int | None = None,
    cnmp_batch: int | None = None,
) -> dict:
    """Both train steps with the networks of `cfg` at the paper preset's batch sizes and seed count
    (the paper gives no batch size: the paper preset's is used) unless given. Each timed epoch
    runs `*_steps` steps; the median of `reps` epochs after a warm-up (compile) epoch is kept."""
    paper = get_config("paper")
    effect = bench_effect_step(
        cfg,
        batch or paper.train.batch_size,
        seeds or len(paper.train.seeds),
        effect_steps,
        reps,
    )
    cnmp = bench_cnmp_step(cfg, cnmp_batch or paper.cnmp.batch_size, cnmp_steps, reps)
    return {
        "effect_samples_per_s": effect["samples_per_s"],
        "effect_samples_per_s_per_model": effect["samples_per_s_per_model"],
        "effect_steps_per_s": effect["steps_per_s"],
        "cnmp_samples_per_s": cnmp["samples_per_s"],
        "cnmp_steps_per_s": cnmp["steps_per_s"],
        "model_preset": cfg.preset,
        "effect": effect,
        "cnmp": cnmp,
    }
