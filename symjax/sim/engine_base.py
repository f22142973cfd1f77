"""What every physics engine shares: the Rollout record, control expansion, input checks and
the per-group batching."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from symjax.sim.scene import Scene

# seconds in the engines' run() and physics steps they stepped, over the process (benchmarks)
_TOTALS = [0.0, 0]


def count_physics(seconds: float, steps: int) -> None:
    """Adds one run to the process's physics totals."""
    _TOTALS[0] += seconds
    _TOTALS[1] += steps


def physics_totals() -> tuple[float, int]:
    """(seconds every engine spent in run(), physics steps they stepped) in this process."""
    return _TOTALS[0], _TOTALS[1]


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
