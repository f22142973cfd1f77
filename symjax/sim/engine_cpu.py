"""The cpu backend: C MuJoCo over all threads through mujoco.rollout."""

from __future__ import annotations

import os
import time
from collections.abc import Sequence

import mujoco
import mujoco.rollout
import numpy as np

from symjax.sim.engine_base import (
    Rollout,
    _as_scenes,
    _check,
    _concat,
    _gather,
    count_physics,
    expand_ctrl,
)
from symjax.sim.scene import Scene


class CpuEngine:
    """C MuJoCo over all threads through mujoco.rollout; one persistent thread pool.

    Several scenes of one size signature run in one rollout call (a model per row); rows go in
    chunks of `chunk` so the per-step state mujoco.rollout returns stays a few hundred MB.
    """

    def __init__(
        self,
        scenes: Scene | Sequence[Scene],
        n_sub: int,
        nthread: int | None = None,
        chunk: int = 512,
    ):
        self.scenes, self.n_sub, self.chunk = _as_scenes(scenes), n_sub, chunk
        self.scene = self.scenes[0]
        self.nthread = nthread or os.cpu_count() or 1
        self._spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        sig = [getattr(s.m, "signature", i) for i, s in enumerate(self.scenes)]
        self.groups = [[i for i, x in enumerate(sig) if x == v] for v in dict.fromkeys(sig)]
        # MjData per thread per group: mujoco.rollout needs datas sized for the group's models
        self._datas = [
            [mujoco.MjData(self.scenes[g[0]].m) for _ in range(self.nthread)] for g in self.groups
        ]
        self._init = [mujoco.MjData(s.m) for s in self.scenes]
        self._pool = mujoco.rollout.Rollout(nthread=self.nthread)

    def initial_state(
        self, qpos: np.ndarray, which: np.ndarray | None = None, qvel: np.ndarray | None = None
    ) -> np.ndarray:
        """Full physics states [B, nstate] with qpos [B, nq] (and qvel [B, nv], default at rest)
        on scene which[i] (default 0)."""
        which = np.zeros(len(qpos), np.int64) if which is None else which
        out = np.empty((qpos.shape[0], mujoco.mj_stateSize(self.scene.m, self._spec)))
        for i, (q, w) in enumerate(zip(qpos, which, strict=True)):
            m, d = self.scenes[w].m, self._init[w]
            mujoco.mj_resetData(m, d)
            d.qpos[:] = q
            if qvel is not None:
                d.qvel[:] = qvel[i]
            mujoco.mj_getState(m, d, out[i], self._spec)
        return out

    def run(
        self,
        qpos: np.ndarray,
        ctrl: np.ndarray,
        which=None,
        qvel=None,
        prev_ctrl=None,
        warmstart=None,
    ) -> Rollout:
        """ctrl [B, T, 7] from qpos [B, nq]; row i on scene which[i] (default all scene 0).
        qvel [B, nv] (default at rest), warmstart [B, nv] (default 0) and prev_ctrl [B, 7]
        (default: hold ctrl[:, 0] in the first interval) continue a previous run from its final
        qvel and qacc_warmstart and its last control point."""
        qpos, ctrl = np.asarray(qpos, np.float64), np.asarray(ctrl, np.float64)
        which = _check(self.scenes, qpos, ctrl, which, qvel, prev_ctrl, warmstart)
        f64 = lambda x: None if x is None else np.asarray(x, np.float64)  # noqa: E731
        qvel, prev, warm = f64(qvel), f64(prev_ctrl), f64(warmstart)
        t0 = time.perf_counter()
        out = _gather(
            self.groups,
            which,
            lambda g, rows: self._run_group(g, rows, qpos, ctrl, which, qvel, prev, warm),
        )
        count_physics(time.perf_counter() - t0, ctrl.shape[0] * ctrl.shape[1] * self.n_sub)
        return out

    def _run_group(self, g, rows, qpos, ctrl, which, qvel=None, prev=None, warm=None) -> Rollout:
        m0 = self.scenes[self.groups[g][0]].m
        nq, nv = m0.nq, m0.nv
        sub = lambda x, r: None if x is None else x[r]  # noqa: E731
        parts = []
        for lo in range(0, len(rows), self.chunk):
            r = rows[lo : lo + self.chunk]
            models = [self.scenes[w].m for w in which[r]]
            init = self.initial_state(qpos[r], which[r], sub(qvel, r))
            steps = expand_ctrl(ctrl[r], self.n_sub, prev=sub(prev, r))
            state, sens = self._pool.rollout(
                models if len(self.groups[g]) > 1 else m0,
                self._datas[g],
                init,
                steps,
                initial_warmstart=sub(warm, r),
            )
            last = state[:, -1]
            before = state[:, -2] if state.shape[1] > 1 else init
            parts.append(
                Rollout(
                    sens[:, self.n_sub - 1 :: self.n_sub],
                    last[:, 1 : 1 + nq].copy(),
                    last[:, 1 + nq : 1 + nq + nv].copy(),
                    np.stack(
                        [
                            self._last_qacc(w, b, a, u)
                            for w, b, a, u in zip(which[r], before, last, steps[:, -1], strict=True)
                        ]
                    ),
                )
            )
        return _concat(parts)

    def _last_qacc(self, w: int, before: np.ndarray, after: np.ndarray, u: np.ndarray):
        """The constraint solver's acceleration [nv] in the step from full state `before` to
        `after` under actuator targets u [8] on scene w: what MuJoCo keeps as qacc_warmstart.

        The velocity change over the step is the implicit integrator's acceleration; for
        implicitfast, (M - h D) dv / h = M qacc with D the velocity derivative of the passive and
        actuator forces, so qacc = dv / h - M^-1 D dv, D dv by a finite difference of those
        forces along dv (linear in the velocity for dampers and position actuators). Other
        integrators get dv / h."""
        m, d = self.scenes[w].m, self._init[w]
        nq, nv, h = m.nq, m.nv, m.opt.timestep
        dv = after[1 + nq : 1 + nq + nv] - before[1 + nq : 1 + nq + nv]
        scale = float(np.abs(dv).max())
        if m.opt.integrator != mujoco.mjtIntegrator.mjINT_IMPLICITFAST or scale == 0.0:
            return dv / h
        mujoco.mj_setState(m, d, before, self._spec)
        d.ctrl[:] = u
        mujoco.mj_forward(m, d)  # M (factorised) and the forces at the step's start
        f0 = d.qfrc_passive + d.qfrc_actuator
        eps = 1e-3 / scale  # a 1e-3 rad/s (m/s) probe along dv
        d.qvel[:] += eps * dv
        mujoco.mj_fwdVelocity(m, d)
        mujoco.mj_fwdActuation(m, d)
        d_dv = (d.qfrc_passive + d.qfrc_actuator - f0) / eps
        out = np.zeros((1, nv))
        mujoco.mj_solveM(m, d, out, d_dv[None])
        return dv / h - out[0]

    def close(self) -> None:
        self._pool.close()
