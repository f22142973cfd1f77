"""Where MJX-JAX collection time goes: steps/s of the same cube interactions under solver,
cone and contact settings, and batch sizes (the physics is changed only for the measurement).

Run: python -m experiments.mjx_profile --out results/bench/mjx_profile.json [--batch 4096]
The settings as collected run at every --batch first, then each variant at the first batch.
Each variant compiles its own rollout (compile time reported apart) and runs the first
`--points` control points of `--batch` exploration interactions twice; the second run is timed.
One JSON line per variant is appended to --out as it finishes, so a run cut short keeps them.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import time
from pathlib import Path

import mujoco

from symjax.sim.backends import WARP_GRAPHS


def _newton(iters: int):
    def f(m):
        m.opt.iterations, m.opt.ls_iterations = iters, iters

    return f


def _ls4(m):
    # MJX runs the line search as a scan of ls_iterations lax.conds: under vmap each cond is a
    # select, so all of them run every Newton iteration, converged or not
    m.opt.ls_iterations = 4


def _pyramidal(m):
    m.opt.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL


def _cg(m):
    m.opt.solver = mujoco.mjtSolver.mjSOL_CG


def _no_constraints(m):
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT


def _condim3(m):
    m.geom_condim[m.geom_condim > 3] = 3


def _tolerance(m):
    m.opt.tolerance = 1e-6  # float32 cannot reach the default 1e-8: every solve runs to the cap


def _gripper_ignores_table(m):
    """Palm and pads stop colliding with the table (12 of the cube's 32 contact slots)."""
    table = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "table")
    m.geom_conaffinity[table] = 1  # objects (contype 1) still land on it
    for name in ("palm", "pad_left", "pad_right"):
        m.geom_conaffinity[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)] = 0


VARIANTS = {
    "as collected (Newton 10/10, elliptic, condim 4)": None,
    "tolerance 1e-6": _tolerance,
    "gripper ignores table": _gripper_ignores_table,
    "line search 4 (Newton 10)": _ls4,
    "Newton 4/4": _newton(4),
    "Newton 2/2": _newton(2),
    "pyramidal cone": _pyramidal,
    "condim 3": _condim3,
    "CG solver": _cg,
    "no constraints: no contacts, no solver (upper bound)": _no_constraints,
}


def _warp_captures() -> int | None:
    """CUDA graphs MuJoCo Warp's callables hold (WARP graph mode: one per set of buffer
    addresses seen): steady at a few when replayed, growing with the steps when every step is
    captured again. None without warp-lang."""
    try:
        from mujoco.mjx.warp import ffi
    except ImportError:
        return None
    reg = getattr(ffi, "_JAX_CALLABLE_VARIADIC_TUPLE_REGISTRY", {})
    return sum(int(getattr(c, "graph_cache_size", 0)) for c in reg.values())


def measure(
    name: str,
    modify,
    batch: int,
    points: int,
    preset: str = "paper",
    reference=None,
    impl: str = "jax",
    warp_graph: str | None = None,
) -> tuple[dict, object]:
    """One variant's row, and its final object positions [batch, 3]; with `reference` (those of
    the settings as collected, same batch) the row says how far the variant's objects end up."""
    from symjax.config import get_config
    from symjax.sim.backends import MjxEngine
    from symjax.sim.explore import plan_interactions, row_seeds
    from symjax.sim.scene import build_scene

    cfg = get_config(preset)
    scene = build_scene("cube")  # cached and shared: the variant changes a copy of its model
    if modify is not None:
        scene = dataclasses.replace(scene, m=copy.deepcopy(scene.m))  # new id: its own rollout
        modify(scene.m)
    plan = plan_interactions(scene, cfg.sim, row_seeds(cfg.collect.seed, 0, 0, batch))
    qpos, ctrl = plan["qpos0"], plan["ctrl"][:, :points]
    engine = MjxEngine(scene, cfg.sim.n_sub, impl=impl, warp_graph=warp_graph)
    t0 = time.perf_counter()
    engine.run(qpos, ctrl)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    roll = engine.run(qpos, ctrl)
    dt = time.perf_counter() - t0
    steps = batch * points * cfg.sim.n_sub
    final = roll.qpos[:, scene.obj_qpos : scene.obj_qpos + 3]
    row = {
        "variant": name,
        "batch": batch,
        "steps": steps,
        "seconds": dt,
        "steps_per_s": steps / dt,
        "compile_s": max(first - dt, 0.0),
        "ms_per_batched_step": 1000 * dt / (points * cfg.sim.n_sub),
        "warp_captures": _warp_captures(),
        "object_z_mean": float(final[:, 2].mean()),
    }
    if reference is not None:
        import numpy as np

        err = np.linalg.norm(final - reference, axis=-1)
        row |= {
            "object_shift_mean_m": float(err.mean()),
            "object_shift_p95_m": float(np.percentile(err, 95)),
        }
    return row, final


def main(argv: list[str] | None = None) -> None:
    import jax

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--batch", type=int, nargs="+", default=[4096])
    ap.add_argument("--points", type=int, default=10, help="control points per interaction")
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--impl", default="jax", choices=["jax", "warp"], help="MJX implementation")
    ap.add_argument(
        "--warp-graph",
        nargs="+",
        default=[None],
        choices=list(WARP_GRAPHS),
        help="warp: CUDA graph modes to compare, each on the batch sweep (default: MJX's own)",
    )
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    device = str(jax.devices()[0].device_kind)
    base = list(VARIANTS)[0]
    runs = [(base, b, gm) for gm in a.warp_graph for b in a.batch]
    runs += [(n, a.batch[0], a.warp_graph[0]) for n in a.variants if n != base]
    finals = {}
    for name, b, gm in runs:  # the batch sweep as collected first, then the variants at batch[0]
        row, final = measure(
            name, VARIANTS[name], b, a.points, reference=finals.get(b), impl=a.impl, warp_graph=gm
        )
        row |= {"device": device, "points": a.points, "impl": a.impl, "warp_graph": gm}
        if name == base and b not in finals:
            finals[b] = final
        with out.open("a") as f:
            f.write(json.dumps(row) + "\n")
        print(
            f"{name:<48} B={b:<6} graph {gm} {row['steps_per_s']:>12,.0f} steps/s  "
            f"compile {row['compile_s']:.1f} s  shift {row.get('object_shift_mean_m', 0):.4f} m",
            flush=True,
        )


if __name__ == "__main__":
    main()
