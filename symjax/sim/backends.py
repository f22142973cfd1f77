"""The physics backends behind one function, make_engine: `cpu` (C MuJoCo, mujoco.rollout),
`mjx` and `mjx-warp` (jit/vmap/scan).

Both take the same initial qpos [B, nq] and the same control-point tensor ctrl [B, T, 7] (and which
of the engine's scenes each row runs on), expand it to per-step actuator targets the same way, and
return sensordata at the end of every control
interval [B, T, nsensordata] plus the final qpos/qvel, so recordings and datasets share one schema.
A run may continue another: given the previous run's final qvel [B, nv], constraint-solver warm
start [B, nv] and last control point [B, 7] (`qvel`, `warmstart`, `prev_ctrl`), it starts from
that velocity and warm start and ramps from that point, so that a rollout split into several runs
follows the one run's trajectory (MuJoCo's Newton solver stops after a few iterations, so at a
contact onset its result depends on the warm start).

The engines live in engine_cpu.py and engine_mjx.py, what they share in engine_base.py; this
module names the backends and builds the engine for one.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import jax

from symjax.sim.engine_base import BackendError, Rollout, expand_ctrl
from symjax.sim.engine_cpu import CpuEngine
from symjax.sim.engine_mjx import OVERFLOWS, WARP_GRAPHS, MjxEngine
from symjax.sim.scene import Scene

__all__ = [
    "BACKENDS",
    "OVERFLOWS",
    "WARP_GRAPHS",
    "Backend",
    "BackendError",
    "CpuEngine",
    "MjxEngine",
    "Rollout",
    "expand_ctrl",
    "make_engine",
    "resolve_backend",
]

Backend = Literal["cpu", "mjx", "mjx-warp"]
BACKENDS = ("auto", "cpu", "mjx", "mjx-warp")


def resolve_backend(name: str) -> Backend:
    """auto -> mjx when JAX sees a GPU, else cpu."""
    if name == "auto":
        return "mjx" if any(d.platform == "gpu" for d in jax.devices()) else "cpu"
    if name not in BACKENDS:
        raise BackendError(f"unknown backend {name!r}: choose {', '.join(BACKENDS)}")
    if name == "mjx-warp":
        # lazy: warp-lang is optional (.[warp]); without it this import prints two warnings
        from mujoco.mjx import warp as mjx_warp

        if not mjx_warp.WARP_INSTALLED:
            raise BackendError(
                "backend mjx-warp needs warp-lang: pip install -e '.[warp]' (a 149 MB wheel)"
            )
    return name  # type: ignore[return-value]


def make_engine(scene: Scene | Sequence[Scene], n_sub: int, backend: str = "auto", mesh=None):
    """The engine for `backend` (auto | cpu | mjx) on this scene (or these scenes). `mesh`
    (symjax.sharding) spreads the mjx batch over JAX devices; the cpu engine ignores it
    (mujoco.rollout uses all threads)."""
    kind = resolve_backend(backend)
    if kind == "cpu":
        return CpuEngine(scene, n_sub)
    return MjxEngine(scene, n_sub, mesh, impl="warp" if kind == "mjx-warp" else "jax")
