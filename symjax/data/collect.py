"""`symjax collect`: exploration of each object into dataset shards, resumable, with a progress
bar."""

from __future__ import annotations

import platform
import time
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from symjax.config import Config
from symjax.data.dataset import DatasetWriter, load_dataset
from symjax.data.stats import dataset_stats, format_stats
from symjax.sharding import make_mesh
from symjax.sim.backends import make_engine, resolve_backend
from symjax.sim.explore import explore, row_seeds
from symjax.sim.primitives import N_PARAMS
from symjax.sim.scene import build_scene, check_mjx


def software_versions() -> dict[str, str]:
    import jax
    import mujoco

    out = {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "mujoco": mujoco.__version__,
        "jax": jax.__version__,
    }
    try:
        from importlib.metadata import version

        out["mujoco-mjx"] = version("mujoco-mjx")
    except Exception:  # noqa: BLE001 - only informational
        pass
    return out


def shard_plan(cfg: Config) -> list[tuple[int, int, int, int]]:
    """[(shard index, object index, first row, end row)]: shards never mix objects."""
    plan, index = [], 0
    for j, _ in enumerate(cfg.collect.objects):
        for lo in range(0, cfg.collect.per_object, cfg.collect.shard_size):
            plan.append((index, j, lo, min(lo + cfg.collect.shard_size, cfg.collect.per_object)))
            index += 1
    return plan


def collect(cfg: Config, out: str | Path, progress: bool = True) -> dict:
    """Write (or finish) the dataset of cfg into `out`; returns the final manifest."""
    backend = resolve_backend(cfg.collect.backend)
    scenes = [build_scene(o) for o in cfg.collect.objects]  # bad names fail here, before any I/O
    mesh = None
    if backend == "mjx":  # the interaction batch is split over these JAX devices
        mesh = make_mesh(cfg.devices)
        for s in scenes:
            check_mjx(s)
    # what the rows depend on: the world and the exploration (not the models, the planner or the
    # device count), so later config fields never orphan a dataset
    identity = {k: v for k, v in cfg.to_dict().items() if k in ("preset", "sim", "collect")}
    writer = DatasetWriter(
        out,
        {
            "config": identity,
            "backend": backend,
            "objects": [s.name for s in scenes],
            "T": cfg.sim.T,
            "K": N_PARAMS,
            "software": software_versions(),
        },
    )
    plan = shard_plan(cfg)
    done = writer.done()
    todo = [p for p in plan if p[0] not in done]
    total = sum(hi - lo for _, _, lo, hi in plan)
    bar = tqdm(
        total=total,
        initial=total - sum(hi - lo for _, _, lo, hi in todo),
        unit="int",
        desc=f"collect [{backend}]",
        disable=not progress,
    )
    t0, engines = time.perf_counter(), {}
    try:
        for index, j, lo, hi in todo:
            scene = scenes[j]
            if j not in engines:
                engines[j] = make_engine(scene, cfg.sim.n_sub, backend, mesh)
            rows = explore(
                scene,
                engines[j],
                cfg.sim,
                row_seeds(cfg.collect.seed, j, lo, hi),
                cfg.collect.batch,
                on_batch=bar.update,
            )
            rows["object"] = np.full(hi - lo, j, np.int32)
            writer.write_shard(index, rows)
    finally:
        bar.close()
        for e in engines.values():
            e.close()
    ds = load_dataset(out, require_complete=False)
    stats = dataset_stats(ds.arrays, ds.objects)
    extra = {
        "stats": stats,
        "counts": stats["counts_per_object"],
        "rows": ds.n,
        "collect_seconds": round(time.perf_counter() - t0, 3),
    }
    if mesh is not None:
        extra["devices"] = mesh.size  # of this (last) call; the rows are the same for any count
    manifest = writer.finalize(extra)
    if progress:
        print(format_stats(stats))
    return manifest
