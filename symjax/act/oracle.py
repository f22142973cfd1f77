"""Oracle parts for the planning ceiling: exact-IK execution and a library of recorded means.

The learned agent plans over the decoder's library and executes with the CNMP. Swapping either
part for its oracle says which one falls short:
- `IkController` executes an action symbol as the exploration primitive it stands for (the
  primitive, direction and lift that the symbol's training interactions had on average), made
  with the same inverse kinematics as the data, from wherever the object now is;
- `data_library` replaces the learned symbols by cells of the recorded interactions themselves
  (primitive x direction sector x lift band per object) and their mean position effects.
Both plug into the same planner, execution loop, tests and success rule as the agent.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from symjax.config import SimConfig
from symjax.library import EffectLibrary
from symjax.sim.primitives import PRIMITIVES, PUSH


@dataclasses.dataclass(frozen=True)
class ActionTable:
    """What each action symbol stands for: primitive [A] int, direction [A] (rad), lift [A] (m),
    support [A] (interactions it was averaged over; 0 = never seen)."""

    primitive: np.ndarray
    direction: np.ndarray
    lift: np.ndarray
    support: np.ndarray


def symbol_table(z_a: np.ndarray, primitive: np.ndarray, params: np.ndarray, n: int) -> ActionTable:
    """The exploration primitive behind each of n action symbols, from interactions with symbols
    z_a [N], primitive labels [N] and parameters params [N, K] (direction, lift, ...): the
    majority primitive, and the circular-mean direction and mean lift of its rows."""
    prim, direc, lift, support = np.zeros(n, int), np.zeros(n), np.zeros(n), np.zeros(n, int)
    for a in range(n):
        sel = z_a == a
        if not sel.any():
            continue
        p = int(np.bincount(primitive[sel], minlength=len(PRIMITIVES)).argmax())
        rows = sel & (primitive == p)
        prim[a], support[a] = p, int(rows.sum())
        direc[a] = float(np.angle(np.exp(1j * params[rows, 0]).mean()))
        lift[a] = float(params[rows, 1].mean())
    return ActionTable(prim, direc, lift, support)


def cells(primitive: np.ndarray, params: np.ndarray, n_dir: int, n_lift: int) -> np.ndarray:
    """Cell of each interaction [N]: primitive x direction sector (n_dir, the first centred on
    0 rad) x lift band (n_lift equal bands of the picks' lift heights; pushes have one)."""
    sector = np.floor((params[:, 0] / (2 * np.pi) * n_dir + 0.5)).astype(int) % n_dir
    lifts = params[:, 1]
    picks = primitive != PUSH
    lo, hi = (lifts[picks].min(), lifts[picks].max()) if picks.any() else (0.0, 1.0)
    band = np.clip(((lifts - lo) / max(hi - lo, 1e-9) * n_lift).astype(int), 0, n_lift - 1)
    band = np.where(picks, band, 0)
    return (primitive * n_dir + sector) * n_lift + band


def data_library(
    effects: np.ndarray,
    objects: np.ndarray,
    primitive: np.ndarray,
    params: np.ndarray,
    n_objects: int,
    n_dir: int = 12,
    n_lift: int = 2,
    threshold: int = 3,
) -> tuple[EffectLibrary, ActionTable]:
    """The oracle library: per object (its index is the object symbol) and cell, the mean
    recorded position effect [T, 3] of its interactions; effects [N, T, 7], objects [N].
    -> (library E [n_objects, A, T, 3] with support counts, the table of what each cell is)."""
    cell = cells(primitive, params, n_dir, n_lift)
    A = len(PRIMITIVES) * n_dir * n_lift
    T = effects.shape[1]
    E = np.zeros((n_objects, A, T, 3), np.float64)
    support = np.zeros((n_objects, A), np.int64)
    np.add.at(E, (objects, cell), effects[..., :3])
    np.add.at(support, (objects, cell), 1)
    E /= np.maximum(support, 1)[..., None, None]
    return EffectLibrary(E.astype(np.float32), support, threshold), symbol_table(
        cell, primitive, params, A
    )


@functools.lru_cache(maxsize=4)
def _trajectories(sim: SimConfig):
    import jax

    from symjax.sim.primitives import primitive_trajectory

    def one(p0, half, prim, direction, lift):
        return primitive_trajectory(
            p0, half, prim, direction, lift, sim.T, sim.distance, sim.ik_iters
        )[0]

    return jax.jit(jax.vmap(one, in_axes=(0, None, 0, 0, 0)))


@dataclasses.dataclass(frozen=True)
class IkController:
    """Executes action symbols as their exploration primitives on one object (half_extent [3],
    m), with the controller interface of the CNMP's `Controller.trajectory`."""

    table: ActionTable
    half_extent: np.ndarray
    sim: SimConfig

    def trajectory(self, z_o, z_a, p0, theta0_raw=None) -> np.ndarray:
        """Joint trajectories [n, T, 7] of symbols z_a [n] from object positions p0 [n, 3];
        z_o and the start pose are those of the data (every primitive starts at home)."""
        import jax.numpy as jnp

        z_a = np.atleast_1d(np.asarray(z_a, int))
        n = len(z_a)
        pad = (1 << max(n - 1, 0).bit_length()) - n  # batches in powers of two: few compiles
        z_a = np.pad(z_a, (0, pad), mode="edge")
        p0 = np.pad(np.broadcast_to(np.asarray(p0, np.float32), (n, 3)), ((0, pad), (0, 0)), "edge")
        t = self.table
        ctrl = _trajectories(self.sim)(
            jnp.asarray(p0),
            jnp.asarray(self.half_extent, jnp.float32),
            jnp.asarray(t.primitive[z_a]),
            jnp.asarray(t.direction[z_a], jnp.float32),
            jnp.asarray(t.lift[z_a], jnp.float32),
        )
        return np.asarray(ctrl, np.float32)[:n]
