"""`symjax bench collect`: physics throughput per backend and batch, and one dataset's wall time."""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

from symjax.config import Config


def machine_name() -> str:
    """'h100', 'h200', ... when JAX sees a GPU, else 'cpu-<n>core'."""
    import jax

    gpus = [d for d in jax.devices() if d.platform == "gpu"]
    if gpus:
        kind = gpus[0].device_kind.lower()
        for tag in ("h200", "h100", "a100", "l4", "v100"):
            if tag in kind:
                return tag
        return kind.replace(" ", "-")
    return f"cpu-{os.cpu_count()}core"


def bench_collect(cfg: Config, batches: list[int], backends: list[str], obj: str = "cube") -> dict:
    """Physics throughput of each backend on the same interactions, per batch size; compile
    apart."""
    from symjax.sim.backends import make_engine
    from symjax.sim.explore import plan_interactions, row_seeds
    from symjax.sim.scene import build_scene

    scene = build_scene(obj)
    steps_per = cfg.sim.T * cfg.sim.n_sub
    # the same interactions for every backend: each batch is sampled (IK included) once
    plans = [
        (b, plan_interactions(scene, cfg.sim, row_seeds(cfg.collect.seed, 0, 0, b)))
        for b in batches
    ]
    out: dict = {}
    for backend in backends:
        is_mjx = backend.startswith("mjx")
        rows = []
        for b, plan in plans:
            engine = make_engine(scene, cfg.sim.n_sub, backend)
            # compiles (mjx, the whole batch: the compile is per padded batch size) / warms the
            # thread pool (cpu: a slice is enough)
            warm = b if is_mjx else min(b, 64)
            t0 = time.perf_counter()
            engine.run(plan["qpos0"][:warm], plan["ctrl"][:warm])
            first = time.perf_counter() - t0
            reps = 1 if is_mjx or b >= 256 else 3
            t0 = time.perf_counter()
            for _ in range(reps):
                engine.run(plan["qpos0"], plan["ctrl"])
            dt = (time.perf_counter() - t0) / reps
            engine.close()
            rows.append(
                {
                    "batch": b,
                    "seconds": dt,
                    "steps_per_s": b * steps_per / dt,
                    "interactions_per_s": b / dt,
                    "compile_s": max(first - dt, 0.0) if is_mjx else 0.0,
                }
            )
        best = max(rows, key=lambda r: r["interactions_per_s"])
        out[backend] = {
            "steps_per_s": best["steps_per_s"],
            "interactions_per_s": best["interactions_per_s"],
            "batch": best["batch"],
            "sweep": rows,
        }
    return out


def bench_dataset(cfg: Config) -> dict:
    """Wall time of `symjax collect` for the preset's whole dataset (fresh directory)."""
    from symjax.data.collect import collect

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        manifest = collect(cfg, Path(tmp) / "ds", progress=False)
        return {
            "preset": cfg.preset,
            "rows": manifest["rows"],
            "backend": manifest["backend"],
            "seconds": time.perf_counter() - t0,
        }
