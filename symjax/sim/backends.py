"""Two physics engines behind one function: `cpu` (C MuJoCo, mujoco.rollout) and `mjx`
(jit/vmap/scan).

Both take the same initial qpos [B, nq] and the same control-point tensor ctrl [B, T, 7] (and which
of the engine's scenes each row runs on), expand it to per-step actuator targets the same way, and
return sensordata at the end of every control
interval [B, T, nsensordata] plus the final qpos/qvel, so recordings and datasets share one schema.
A run may continue another: given the previous run's final qvel [B, nv], constraint-solver warm
start [B, nv] and last control point [B, 7] (`qvel`, `warmstart`, `prev_ctrl`), it starts from
that velocity and warm start and ramps from that point, so that a rollout split into several runs
follows the one run's trajectory (MuJoCo's Newton solver stops after a few iterations, so at a
contact onset its result depends on the warm start).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from typing import Literal

import mujoco
import mujoco.rollout
import numpy as np

from symjax.sim.scene import Scene

Backend = Literal["cpu", "mjx", "mjx-warp"]
BACKENDS = ("auto", "cpu", "mjx", "mjx-warp")


class BackendError(RuntimeError):
    """A backend that cannot run here (no GPU for mjx, bad shapes); the message says why."""


@dataclasses.dataclass(frozen=True)
class Rollout:
    """What a physics run returns. sensordata [B, T, ns] at control points; qpos [B, nq];
    qvel [B, nv]; qacc_warmstart [B, nv], the solver warm start a run continuing this one starts
    from (the solver's acceleration in the last step: MJX returns it, C MuJoCo's rollout does
    not, so CpuEngine recovers it from the last step's velocity change, see _last_qacc)."""

    sensordata: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    qacc_warmstart: np.ndarray | None = None


def expand_ctrl(ctrl, n_sub: int, xp=np, prev=None):
    """Control points [..., T, 7] -> actuator targets [..., T * n_sub, 8].

    In interval k the targets ramp linearly from point k-1 to point k (interval 0 holds point 0, or
    ramps from `prev` [..., 7], the point before the first, when a run continues another), so that
    the reading at the end of interval k belongs to point k. The gripper command drives both
    fingers.
    """
    first = ctrl[..., :1, :] if prev is None else xp.asarray(prev, ctrl.dtype)[..., None, :]
    prev = xp.concatenate([first, ctrl[..., :-1, :]], axis=-2)
    frac = (xp.arange(1, n_sub + 1) / n_sub).astype(ctrl.dtype)
    steps = prev[..., :, None, :] + frac[:, None] * (ctrl - prev)[..., :, None, :]
    steps = steps.reshape(ctrl.shape[:-2] + (ctrl.shape[-2] * n_sub, ctrl.shape[-1]))
    return xp.concatenate([steps, steps[..., -1:]], axis=-1)


def resolve_backend(name: str) -> Backend:
    """auto -> mjx when JAX sees a GPU, else cpu."""
    if name == "auto":
        import jax

        return "mjx" if any(d.platform == "gpu" for d in jax.devices()) else "cpu"
    if name not in BACKENDS:
        raise BackendError(f"unknown backend {name!r}: choose {', '.join(BACKENDS)}")
    if name == "mjx-warp":
        from mujoco.mjx import warp as mjx_warp

        if not mjx_warp.WARP_INSTALLED:
            raise BackendError(
                "backend mjx-warp needs warp-lang: pip install -e '.[warp]' (a 149 MB wheel)"
            )
    return name  # type: ignore[return-value]


def _as_scenes(scenes: Scene | Sequence[Scene]) -> tuple[Scene, ...]:
    """One scene or several; several must agree on nq, nv and the sensors (rows are stacked)."""
    out = tuple(scenes) if isinstance(scenes, (list, tuple)) else (scenes,)
    if not out:
        raise BackendError("an engine needs at least one scene")
    first = out[0]
    for s in out[1:]:
        if (s.m.nq, s.m.nv, s.m.nsensordata, s.sensors) != (
            first.m.nq,
            first.m.nv,
            first.m.nsensordata,
            first.sensors,
        ):
            raise BackendError(
                f"scenes {first.name!r} and {s.name!r} cannot share an engine: their state "
                "or sensor layouts differ"
            )
    return out


def _check(
    scenes: tuple[Scene, ...], qpos, ctrl, which, qvel=None, prev_ctrl=None, warmstart=None
) -> np.ndarray:
    """Validates one run's inputs; returns `which` as int indices [B] (all 0 when None)."""
    nq, nv = scenes[0].m.nq, scenes[0].m.nv
    if qpos.ndim != 2 or qpos.shape[1] != nq or len(qpos) == 0:
        raise BackendError(f"qpos must be [B >= 1, {nq}], got {list(qpos.shape)}")
    if ctrl.ndim != 3 or ctrl.shape[2] != 7 or ctrl.shape[0] != qpos.shape[0]:
        raise BackendError(f"ctrl must be [B={qpos.shape[0]}, T, 7], got {list(ctrl.shape)}")
    if not (np.isfinite(qpos).all() and np.isfinite(ctrl).all()):
        raise BackendError("qpos or ctrl holds NaN or inf")
    for name, x, width in (
        ("qvel", qvel, nv),
        ("prev_ctrl", prev_ctrl, 7),
        ("warmstart", warmstart, nv),
    ):
        if x is None:
            continue
        if np.shape(x) != (len(qpos), width):
            raise BackendError(f"{name} must be [B={len(qpos)}, {width}], got {list(np.shape(x))}")
        if not np.isfinite(x).all():
            raise BackendError(f"{name} holds NaN or inf")
    which = np.zeros(len(qpos), np.int64) if which is None else np.asarray(which)
    if which.shape != (len(qpos),) or not np.issubdtype(which.dtype, np.integer):
        raise BackendError(f"which must be [B={len(qpos)}] scene indices, got {which!r}")
    if len(which) and (which.min() < 0 or which.max() >= len(scenes)):
        raise BackendError(f"which holds indices outside the engine's {len(scenes)} scenes")
    return which.astype(np.int64)


def _gather(groups: list[list[int]], which: np.ndarray, run_group, fetch=None) -> Rollout:
    """Runs each group's rows with run_group(group index, row indices) and puts the rows back in
    their order. With `fetch`, run_group may return work in flight (JAX dispatches
    asynchronously) and fetch(output, n rows) -> Rollout collects it after every group has been
    started, so that the device runs one group while the host compiles the next."""
    todo = [(g, np.flatnonzero(np.isin(which, members))) for g, members in enumerate(groups)]
    todo = [(g, rows) for g, rows in todo if len(rows)]
    started = [run_group(g, rows) for g, rows in todo]
    if fetch is not None:
        started = [fetch(out, len(rows)) for (_, rows), out in zip(todo, started, strict=True)]
    order = np.argsort(np.concatenate([rows for _, rows in todo]), kind="stable")
    return _concat(started, order)


def _concat(rolls: list[Rollout], order: np.ndarray | None = None) -> Rollout:
    """Rollouts stacked along the batch (then reordered by `order`); a field that some rollout
    lacks (None) is None."""

    def stack(name):
        parts = [getattr(r, name) for r in rolls]
        if any(x is None for x in parts):
            return None
        a = np.concatenate(parts)
        return a if order is None else a[order]

    return Rollout(*(stack(f.name) for f in dataclasses.fields(Rollout)))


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
        return _gather(
            self.groups,
            which,
            lambda g, rows: self._run_group(g, rows, qpos, ctrl, which, qvel, prev, warm),
        )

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


def _rollout_fn(model_of, dx0, n_sub: int, flags: bool = False):
    """One scene's MJX rollout: (k [] its index in the group, qpos [nq], qvel [nv], warm [nv]
    the solver warm start, prev [7] the control point interval 0 ramps from, ctrl [T, 7]) ->
    (sensordata [T, ns] at the control points, final qpos, qvel, qacc_warmstart); model_of(k)
    gives its model. With `flags` (MuJoCo Warp) it also returns the world's overflow bits, which
    Warp sets and never clears during the run."""
    import jax
    import jax.numpy as jnp
    from mujoco import mjx

    def one(k, qpos, qvel, warm, prev, ctrl):
        mx = model_of(k)
        steps = expand_ctrl(ctrl, n_sub, xp=jnp, prev=prev).reshape(ctrl.shape[0], n_sub, -1)

        def substep(dx, u):
            return mjx.step(mx, dx.replace(ctrl=u)), None

        def point(dx, us):
            dx, _ = jax.lax.scan(substep, dx, us)
            # like mujoco.rollout: the sensordata computed inside the last step (its
            # pre-integration state), which mjx.step leaves on the returned data
            return dx, dx.sensordata

        dx = dx0.replace(qpos=qpos, qvel=qvel, qacc_warmstart=warm)
        dx, sens = jax.lax.scan(point, dx, steps)
        out = (sens, dx.qpos, dx.qvel, dx.qacc_warmstart)
        return out + ((dx._impl.overflow,) if flags else ())

    return one


# (ids of a group's scenes, n_sub, impl, warp graph) -> (scenes, rollout): one compile per group
# and shape
_MJX_FNS: dict = {}


WARP_GRAPHS = ("WARP", "WARP_STAGED", "WARP_STAGED_EX", "NONE")  # MuJoCo Warp's CUDA graph modes

# MuJoCo Warp's buffer overflows (mujoco_warp OverflowType bits): any of them means a world lost
# contacts or constraint rows. Its other bits (solver and line-search iteration limits reached)
# are normal, as in C MuJoCo.
OVERFLOWS = {
    1 << 0: "constraint rows (njmax)",
    1 << 1: "constraint nonzeros (njmax_nnz)",
    1 << 2: "broadphase pairs (naconmax)",
    1 << 3: "contacts (naconmax)",
    1 << 4: "convex collision calls (naccdmax)",
    1 << 5: "height-field contacts",
    1 << 7: "island dofs (nvmax)",
    1 << 8: "EPA horizon",
}


def _check_overflow(bits: np.ndarray) -> None:
    """Raises when any world of a MuJoCo Warp rollout overflowed one of its buffers."""
    bits = np.asarray(bits).astype(np.int64)
    hit = [name for bit, name in OVERFLOWS.items() if (bits & bit).any()]
    if hit:
        n = int((bits & sum(OVERFLOWS)).astype(bool).sum())
        raise BackendError(
            f"MuJoCo Warp overflowed its {', '.join(hit)} buffers in {n} of {len(bits)} worlds: "
            "their contacts would be wrong, so the batch is refused"
        )


class MjxEngine:
    """MJX: jit(vmap(scan over control points(scan over substeps(mjx.step)))).

    impl "jax" (backend mjx): scenes whose MJX models differ only in arrays (symjax.sim.stack:
    the cube and the blocks) share one compiled rollout, each row selecting its scene's arrays,
    so one call fills the GPU with all of them. The model is closed over as a constant
    (16x faster than passing it as an argument), and one compiled function serves every engine of
    the same scenes. With a mesh of several devices the batch is split over its "data" axis
    (padded to a multiple of the device count); the scenes are independent, so each device runs
    its shard alone (the only collectives are one-boolean all-reduces of the solver's vmapped
    while-loop conditions).

    impl "warp" (backend mjx-warp): the same rollout on MuJoCo Warp's kernels (batched worlds
    under vmap), one scene per group and one device; needs warp-lang. `warp_graph` names the
    CUDA graph capture of each step (warp.JaxCallableGraphMode: WARP, MJX's default on a GPU,
    WARP_STAGED, WARP_STAGED_EX or NONE); None leaves MJX's default.
    """

    def __init__(
        self,
        scenes: Scene | Sequence[Scene],
        n_sub: int,
        mesh=None,
        impl: str = "jax",
        warp_graph: str | None = None,
    ):
        from symjax.sim import stack

        self.scenes, self.n_sub, self.mesh, self.impl = _as_scenes(scenes), n_sub, mesh, impl
        self.scene = self.scenes[0]
        if impl not in ("jax", "warp"):
            raise BackendError(f"unknown MJX impl {impl!r}: choose jax or warp")
        if impl == "warp" and mesh is not None and mesh.size > 1:
            raise BackendError("backend mjx-warp runs on one device; pass --devices 1")
        if warp_graph not in (None, *WARP_GRAPHS):
            raise BackendError(f"unknown Warp graph mode {warp_graph!r}: choose {WARP_GRAPHS}")
        mxs = [self._put(s, "jax") for s in self.scenes]  # the MJX check; warp sizes follow it
        self.groups = stack.groups(mxs) if impl == "jax" else [[i] for i in range(len(mxs))]
        self._fns = []
        for members in self.groups:
            key = (tuple(id(self.scenes[i]) for i in members), n_sub, impl, warp_graph)
            if key not in _MJX_FNS:  # the scenes are kept in the value so their ids stay unique
                if impl == "jax":
                    fn = self._build([mxs[i] for i in members], n_sub)
                else:
                    fn = self._build_warp(
                        self.scenes[members[0]], mxs[members[0]], n_sub, warp_graph
                    )
                _MJX_FNS[key] = ([self.scenes[i] for i in members], fn)
            self._fns.append(_MJX_FNS[key][1])

    @staticmethod
    def _put(scene: Scene, impl: str, graph_mode=None):
        from mujoco import mjx

        try:
            return mjx.put_model(scene.m, impl=impl, graph_mode=graph_mode)
        except NotImplementedError as exc:
            raise BackendError(f"MJX cannot simulate object {scene.name!r}: {exc}") from None

    @staticmethod
    def _build(mxs: list, n_sub: int):
        import jax
        from mujoco import mjx

        from symjax.sim import stack

        model, stacked = stack.stack(mxs)
        dx0 = mjx.make_data(mxs[0])
        return jax.jit(jax.vmap(_rollout_fn(lambda k: stack.select(model, stacked, k), dx0, n_sub)))

    @staticmethod
    def _build_warp(scene: Scene, mx_jax, n_sub: int, graph: str | None = None):
        """A rollout on MuJoCo Warp. Its contact and constraint buffers are sized up front
        (naconmax counts contacts over all worlds of a batch), so there is one jitted rollout per
        (padded) batch size; each world gets room for as many contacts and constraint rows as
        MJX-JAX allots this scene (its static slots: an upper bound), at least 64 and 256, and
        for one convex (GJK/EPA) call per geom pair that passes the collision filter (an exact
        bound: Warp's default, naconmax, sized its EPA buffers 8x larger for these scenes and ran
        out of an H100's memory above 16,384 worlds). A world that overflows a buffer anyway is
        an error (OVERFLOWS), never a silently dropped contact."""
        import functools

        import jax
        import warp
        from mujoco import mjx

        mode = None if graph is None else getattr(warp.JaxCallableGraphMode, graph)
        mx = MjxEngine._put(scene, "warp", mode)
        # no printf from the kernels: the line search ends at ls_iterations as it does in C
        # MuJoCo, and Warp's overflow warning would print once per world and step
        mx = mx.replace(opt=mx.opt.replace(_impl=mx.opt._impl.replace(warn_overflow=0)))
        probe = mjx.make_data(mx_jax)
        per_world = max(64, int(probe._impl.contact.dist.shape[0]))
        njmax = max(256, int(probe._impl.efc_J.shape[0]))
        ccd_per_world = max(1, len(mx._impl.nxn_geom_pair_filtered))

        @functools.cache
        def for_batch(batch: int):
            dx0 = mjx.make_data(
                scene.m,
                impl="warp",
                naconmax=batch * per_world,
                naccdmax=batch * ccd_per_world,
                njmax=njmax,
            )
            return jax.jit(jax.vmap(_rollout_fn(lambda k: mx, dx0, n_sub, flags=True)))

        return lambda k, qpos, *rest: for_batch(len(qpos))(k, qpos, *rest)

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
        which = _check(
            self.scenes, np.asarray(qpos), np.asarray(ctrl), which, qvel, prev_ctrl, warmstart
        )
        qpos, ctrl = np.asarray(qpos, np.float32), np.asarray(ctrl, np.float32)
        zeros = np.zeros((len(qpos), self.scenes[0].m.nv), np.float32)
        f32 = lambda x: zeros if x is None else np.asarray(x, np.float32)  # noqa: E731
        qvel, warm = f32(qvel), f32(warmstart)
        prev = ctrl[:, 0] if prev_ctrl is None else np.asarray(prev_ctrl, np.float32)

        def run_group(g, rows):
            # padded (with copies of the first row) to a power of two: one compile serves
            # batches of 513..1024 rows, say, instead of one compile per batch size
            n = len(rows)
            padded = np.concatenate([rows, np.full((1 << (n - 1).bit_length()) - n, rows[0])])
            k = np.searchsorted(self.groups[g], which[padded]).astype(np.int32)
            args = (k, qpos[padded], qvel[padded], warm[padded], prev[padded], ctrl[padded])
            if self.mesh is not None and self.mesh.size > 1:
                from symjax.sharding import shard_batch  # jax only when used

                args, _ = shard_batch(args, self.mesh)
            return self._fns[g](*args)  # dispatched, not waited for

        def fetch(out, n):
            from symjax.sharding import to_host

            out = [x[:n] for x in to_host(out)]
            if len(out) == 5:  # MuJoCo Warp's per-world overflow bits
                _check_overflow(out.pop())
            return Rollout(*out)

        return _gather(self.groups, which, run_group, fetch)

    def close(self) -> None:
        pass


def make_engine(scene: Scene | Sequence[Scene], n_sub: int, backend: str = "auto", mesh=None):
    """The engine for `backend` (auto | cpu | mjx) on this scene (or these scenes). `mesh`
    (symjax.sharding) spreads the mjx batch over JAX devices; the cpu engine ignores it
    (mujoco.rollout uses all threads)."""
    kind = resolve_backend(backend)
    if kind == "cpu":
        return CpuEngine(scene, n_sub)
    return MjxEngine(scene, n_sub, mesh, impl="warp" if kind == "mjx-warp" else "jax")
