"""Two physics engines behind one function: `cpu` (C MuJoCo, mujoco.rollout) and `mjx`
(jit/vmap/scan).

Both take the same initial qpos [B, nq] and the same control-point tensor ctrl [B, T, 7], expand it
to per-step actuator targets the same way, and return sensordata at the end of every control
interval [B, T, nsensordata] plus the final qpos/qvel, so recordings and datasets share one schema.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Literal

import mujoco
import mujoco.rollout
import numpy as np

from symjax.sim.scene import Scene

Backend = Literal["cpu", "mjx"]


class BackendError(RuntimeError):
    """A backend that cannot run here (no GPU for mjx, bad shapes); the message says why."""


@dataclasses.dataclass(frozen=True)
class Rollout:
    """What a physics run returns. sensordata [B, T, ns] at control points; qpos [B, nq];
    qvel [B, nv]."""

    sensordata: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray


def expand_ctrl(ctrl, n_sub: int, xp=np):
    """Control points [..., T, 7] -> actuator targets [..., T * n_sub, 8].

    In interval k the targets ramp linearly from point k-1 to point k (interval 0 holds point 0), so
    that the reading at the end of interval k belongs to point k. The gripper command drives both
    fingers.
    """
    prev = xp.concatenate([ctrl[..., :1, :], ctrl[..., :-1, :]], axis=-2)
    frac = (xp.arange(1, n_sub + 1) / n_sub).astype(ctrl.dtype)
    steps = prev[..., :, None, :] + frac[:, None] * (ctrl - prev)[..., :, None, :]
    steps = steps.reshape(ctrl.shape[:-2] + (ctrl.shape[-2] * n_sub, ctrl.shape[-1]))
    return xp.concatenate([steps, steps[..., -1:]], axis=-1)


def resolve_backend(name: str) -> Backend:
    """auto -> mjx when JAX sees a GPU, else cpu."""
    if name == "auto":
        import jax

        return "mjx" if any(d.platform == "gpu" for d in jax.devices()) else "cpu"
    if name not in ("cpu", "mjx"):
        raise BackendError(f"unknown backend {name!r}: choose auto, cpu or mjx")
    return name  # type: ignore[return-value]


def _check(scene: Scene, qpos: np.ndarray, ctrl: np.ndarray) -> None:
    if qpos.ndim != 2 or qpos.shape[1] != scene.m.nq:
        raise BackendError(f"qpos must be [B, {scene.m.nq}], got {list(qpos.shape)}")
    if ctrl.ndim != 3 or ctrl.shape[2] != 7 or ctrl.shape[0] != qpos.shape[0]:
        raise BackendError(f"ctrl must be [B={qpos.shape[0]}, T, 7], got {list(ctrl.shape)}")
    if not (np.isfinite(qpos).all() and np.isfinite(ctrl).all()):
        raise BackendError("qpos or ctrl holds NaN or inf")


class CpuEngine:
    """C MuJoCo over all threads through mujoco.rollout; one persistent thread pool."""

    def __init__(self, scene: Scene, n_sub: int, nthread: int | None = None):
        self.scene, self.n_sub = scene, n_sub
        self.nthread = nthread or os.cpu_count() or 1
        self._datas = [mujoco.MjData(scene.m) for _ in range(self.nthread)]
        self._pool = mujoco.rollout.Rollout(nthread=self.nthread)
        self._spec = mujoco.mjtState.mjSTATE_FULLPHYSICS

    def initial_state(self, qpos: np.ndarray) -> np.ndarray:
        m, d = self.scene.m, self._datas[0]
        out = np.empty((qpos.shape[0], mujoco.mj_stateSize(m, self._spec)))
        for i, q in enumerate(qpos):
            mujoco.mj_resetData(m, d)
            d.qpos[:] = q
            mujoco.mj_getState(m, d, out[i], self._spec)
        return out

    def run(self, qpos: np.ndarray, ctrl: np.ndarray) -> Rollout:
        qpos, ctrl = np.asarray(qpos, np.float64), np.asarray(ctrl, np.float64)
        _check(self.scene, qpos, ctrl)
        m = self.scene.m
        state, sens = self._pool.rollout(
            m, self._datas, self.initial_state(qpos), expand_ctrl(ctrl, self.n_sub)
        )
        at_points = sens[:, self.n_sub - 1 :: self.n_sub]
        last = state[:, -1]
        return Rollout(
            at_points, last[:, 1 : 1 + m.nq].copy(), last[:, 1 + m.nq : 1 + m.nq + m.nv].copy()
        )

    def close(self) -> None:
        self._pool.close()


# (id(scene), n_sub) -> (scene, jitted rollout): one compile per scene and shape
_MJX_FNS: dict = {}


class MjxEngine:
    """MJX (impl jax): jit(vmap(scan over control points(scan over substeps(mjx.step)))).

    The model is closed over as a constant (MJX_NOTES: 16x faster than passing it as an argument),
    and one compiled function serves every engine and batch of the same scene and size. With a
    mesh of several devices the batch is split over its "data" axis (padded to a multiple of the
    device count); the scenes are independent, so each device runs its shard alone (the only
    collectives are one-boolean all-reduces of the solver's vmapped while-loop conditions).
    """

    def __init__(self, scene: Scene, n_sub: int, mesh=None):
        self.scene, self.n_sub, self.mesh = scene, n_sub, mesh
        key = (id(scene), n_sub)
        if key not in _MJX_FNS:  # the scene is kept in the value so its id stays unique
            _MJX_FNS[key] = (scene, self._build(scene, n_sub))
        self._fn = _MJX_FNS[key][1]

    @staticmethod
    def _build(scene: Scene, n_sub: int):
        import jax
        import jax.numpy as jnp
        from mujoco import mjx

        try:
            mx = mjx.put_model(scene.m, impl="jax")
        except NotImplementedError as exc:
            raise BackendError(f"MJX cannot simulate object {scene.name!r}: {exc}") from None
        dx0 = mjx.make_data(mx)

        def one(qpos, ctrl):  # single scene: qpos [nq], ctrl [T, 7]
            steps = expand_ctrl(ctrl, n_sub, xp=jnp).reshape(ctrl.shape[0], n_sub, -1)

            def substep(dx, u):
                return mjx.step(mx, dx.replace(ctrl=u)), None

            def point(dx, us):
                dx, _ = jax.lax.scan(substep, dx, us)
                # like mujoco.rollout: the sensordata computed inside the last step (its
                # pre-integration state), which mjx.step leaves on the returned data
                return dx, dx.sensordata

            dx, sens = jax.lax.scan(point, dx0.replace(qpos=qpos), steps)
            return sens, dx.qpos, dx.qvel

        return jax.jit(jax.vmap(one))

    def run(self, qpos: np.ndarray, ctrl: np.ndarray) -> Rollout:
        _check(self.scene, np.asarray(qpos), np.asarray(ctrl))
        qpos, ctrl = np.asarray(qpos, np.float32), np.asarray(ctrl, np.float32)
        if self.mesh is not None and self.mesh.size > 1:
            from symjax.sharding import shard_batch, to_host, unpad  # jax only when used

            args, n = shard_batch((qpos, ctrl), self.mesh)
            return Rollout(*unpad(to_host(self._fn(*args)), n))
        sens, qp, qv = self._fn(qpos, ctrl)
        return Rollout(np.asarray(sens), np.asarray(qp), np.asarray(qv))

    def close(self) -> None:
        pass


def make_engine(scene: Scene, n_sub: int, backend: str = "auto", mesh=None):
    """The engine for `backend` (auto | cpu | mjx) on this scene. `mesh` (symjax.sharding) spreads
    the mjx batch over JAX devices; the cpu engine ignores it (mujoco.rollout uses all threads)."""
    kind = resolve_backend(backend)
    return CpuEngine(scene, n_sub) if kind == "cpu" else MjxEngine(scene, n_sub, mesh)


def simulate(scene: Scene, qpos, ctrl, n_sub: int, backend: str = "auto") -> Rollout:
    """One-shot convenience: run ctrl [B, T, 7] from qpos [B, nq] on the chosen backend."""
    engine = make_engine(scene, n_sub, backend)
    try:
        return engine.run(qpos, ctrl)
    finally:
        engine.close()
