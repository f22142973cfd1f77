"""The mjx and mjx-warp backends: MJX rollouts on MJX-JAX or MuJoCo Warp kernels."""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from symjax.sim.engine_base import (
    BackendError,
    Rollout,
    _as_scenes,
    _check,
    _gather,
    count_physics,
    expand_ctrl,
)
from symjax.sim.scene import Scene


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

        t0 = time.perf_counter()
        out = _gather(self.groups, which, run_group, fetch)
        count_physics(time.perf_counter() - t0, ctrl.shape[0] * ctrl.shape[1] * self.n_sub)
        return out

    def close(self) -> None:
        pass
