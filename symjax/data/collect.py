"""`symjax collect`: exploration of each object into dataset shards, resumable, with a progress
bar."""

from __future__ import annotations

import platform
import time
from importlib.metadata import version
from pathlib import Path

import jax
import mujoco
import numpy as np
from tqdm.auto import tqdm

from symjax.config import Config
from symjax.data.dataset import MANIFEST, DatasetWriter, load_dataset, read_manifest
from symjax.data.stats import dataset_stats, format_stats
from symjax.sharding import make_mesh
from symjax.sim.backends import make_engine, resolve_backend
from symjax.sim.explore import plan_interactions, record, row_seeds
from symjax.sim.objects import ObjectError
from symjax.sim.primitives import N_PARAMS
from symjax.sim.primitives import VERSION as PRIMITIVES_VERSION
from symjax.sim.scene import build_scene, check_mjx, file_hashes
from symjax.validate import check_fits, machine_memory


def software_versions() -> dict[str, str]:
    out = {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "mujoco": mujoco.__version__,
        "jax": jax.__version__,
    }
    try:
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


def waves(todo: list[tuple[int, int, int, int]], batch: int) -> list[list[tuple]]:
    """The pending shards grouped into physics calls: each object's shards in runs of up to
    `batch` rows (at least one shard), and the k-th run of every object in call k, so that one
    call holds every object (the mjx engine runs all objects of one compile group in one batch)."""
    runs: dict[int, list[list[tuple]]] = {}
    for shard in todo:
        mine = runs.setdefault(shard[1], [[]])
        rows = sum(hi - lo for _, _, lo, hi in mine[-1])
        if mine[-1] and rows + shard[3] - shard[2] > batch:
            mine.append([])
        mine[-1].append(shard)
    n = max((len(r) for r in runs.values()), default=0)
    return [[s for j in sorted(runs) if k < len(runs[j]) for s in runs[j][k]] for k in range(n)]


def run_wave(cfg: Config, scenes, engine, wave: list[tuple]) -> list[tuple[int, dict]]:
    """Plans, simulates in one engine call and records the shards of one wave -> [(shard index,
    rows)]."""
    seeds = [row_seeds(cfg.collect.seed, j, lo, hi) for _, j, lo, hi in wave]
    plans = [plan_interactions(scenes[w[1]], cfg.sim, s) for w, s in zip(wave, seeds, strict=True)]
    which = np.concatenate([np.full(hi - lo, j) for _, j, lo, hi in wave])
    sens = engine.run(
        np.concatenate([p["qpos0"] for p in plans]),
        np.concatenate([p["ctrl"] for p in plans]),
        which,
    ).sensordata
    out, lo_row = [], 0
    for (index, j, lo, hi), plan, s in zip(wave, plans, seeds, strict=True):
        rows = record(scenes[j], cfg.sim, plan, sens[lo_row : lo_row + hi - lo], s)
        rows["object"] = np.full(hi - lo, j, np.int32)
        out.append((index, rows))
        lo_row += hi - lo
    return out


def _recorded_backend(out: str | Path, backend: str) -> str:
    """collect.backend as the dataset's identity records it: the backend it resolves to (auto
    and cpu that both step on the cpu backend make one dataset), or "auto" for a dataset in
    `out` recorded so before the choice was resolved, whose rows came from `backend`."""
    path = Path(out) / MANIFEST
    old = read_manifest(path) if path.is_file() else {}
    recorded = old
    for key in ("config", "collect", "backend"):
        recorded = recorded.get(key) if isinstance(recorded, dict) else None
    return "auto" if recorded == "auto" and old.get("backend") == backend else backend


def collect(cfg: Config, out: str | Path, progress: bool = True) -> dict:
    """Write (or finish) the dataset of cfg into `out`; returns the final manifest."""
    check_fits(cfg, machine_memory())
    backend = resolve_backend(cfg.collect.backend)
    scenes = [build_scene(o) for o in cfg.collect.objects]  # bad names fail here, before any I/O
    names = [s.name for s in scenes]
    for name in dict.fromkeys(n for n in names if names.count(n) > 1):
        files = [str(o) for o, n in zip(cfg.collect.objects, names, strict=True) if n == name]
        raise ObjectError(
            f"collect.objects: {' and '.join(files)} are both named {name!r}; the dataset tells "
            "objects apart by name: give one of them another body (or file) name"
        )
    mesh = None
    if backend.startswith("mjx"):  # the interaction batch is split over these JAX devices
        mesh = make_mesh(cfg.devices)
        for s in scenes:
            check_mjx(s)
    # what the rows depend on: the world and the exploration (not the models, the planner or the
    # device count), so later config fields never orphan a dataset
    identity = {k: v for k, v in cfg.to_dict().items() if k in ("preset", "sim", "collect")}
    identity["collect"]["backend"] = _recorded_backend(out, backend)
    plan = shard_plan(cfg)
    writer = DatasetWriter(
        out,
        {
            "config": identity,
            "backend": backend,
            "objects": [s.name for s in scenes],
            "files": file_hashes(cfg.collect.objects),
            # [shard index, object name, rows] of every shard: loads check the shards against it
            "plan": [[i, scenes[j].name, hi - lo] for i, j, lo, hi in plan],
            "T": cfg.sim.T,
            "K": N_PARAMS,
            "primitives": PRIMITIVES_VERSION,
            "software": software_versions(),
        },
    )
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
    t0, engine = time.perf_counter(), None
    try:
        for wave in waves(todo, cfg.collect.batch):
            if engine is None:  # one engine for every object: mjx compiles once per group
                engine = make_engine(scenes, cfg.sim.n_sub, backend, mesh)
            for index, rows in run_wave(cfg, scenes, engine, wave):
                writer.write_shard(index, rows)
            bar.update(sum(hi - lo for _, _, lo, hi in wave))
    finally:
        bar.close()
        if engine is not None:
            engine.close()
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
