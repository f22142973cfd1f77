"""`symjax bench`: speed measured on the current machine, written as JSON and a markdown table."""

from __future__ import annotations

import dataclasses
import json
import os
import platform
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
    out: dict = {}
    for backend in backends:
        rows = []
        for b in batches:
            plan = plan_interactions(scene, cfg.sim, row_seeds(cfg.collect.seed, 0, 0, b))
            engine = make_engine(scene, cfg.sim.n_sub, backend)
            t0 = time.perf_counter()
            engine.run(plan["qpos0"], plan["ctrl"])  # compiles (mjx) / warms the pool (cpu)
            first = time.perf_counter() - t0
            reps = 1 if backend == "mjx" or b >= 256 else 3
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
                    "compile_s": max(first - dt, 0.0) if backend == "mjx" else 0.0,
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


def to_markdown(res: dict) -> str:
    lines = [
        f"### collect on {res['machine']}",
        "",
        "| backend | batch | physics steps/s | interactions/s | compile s |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    for backend, r in res.get("collect", {}).items():
        for row in r["sweep"]:
            lines.append(
                f"| {backend} | {row['batch']} | {row['steps_per_s']:,.0f} | "
                f"{row['interactions_per_s']:,.1f} | {row['compile_s']:.1f} |"
            )
    if "dataset" in res:
        d = res["dataset"]
        lines += [
            "",
            f"`{d['preset']}` dataset: {d['rows']} interactions in {d['seconds']:.1f} s "
            f"({d['backend']} backend)",
        ]
    return "\n".join(lines)


def run_bench(
    what: str,
    cfg: Config,
    out: Path,
    machine: str | None = None,
    batches: list[int] | None = None,
    backends: list[str] | None = None,
    dataset: bool = True,
) -> dict:
    import jax

    from symjax.sim.backends import resolve_backend

    machine = machine or machine_name()
    gpu = resolve_backend("auto") == "mjx"
    backends = backends or (["mjx", "cpu"] if gpu else ["cpu"])
    batches = batches or ([64, 256, 1024, 4096, 8192] if gpu else [16, 64, 256])
    path = out / f"{machine}.json"
    res = json.loads(path.read_text()) if path.exists() else {}
    res |= {
        "machine": machine,
        "platform": platform.platform(),
        "cpus": os.cpu_count(),
        "devices": [str(d) for d in jax.devices()],
        "preset": cfg.preset,
    }
    if what in ("collect", "all"):
        res["collect"] = bench_collect(cfg, batches, backends)
    if what in ("collect", "all") and dataset:
        res["dataset"] = bench_dataset(
            dataclasses.replace(
                cfg, collect=dataclasses.replace(cfg.collect, backend="mjx" if gpu else "cpu")
            )
        )
    res["markdown"] = to_markdown(res)
    out.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(res, indent=1, sort_keys=True, default=float))
    os.replace(tmp, path)
    (out / f"{machine}.md").write_text(res["markdown"] + "\n")
    return res


__all__ = ["run_bench", "machine_name"]
