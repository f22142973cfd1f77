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
from symjax.data.stats import cells
from symjax.library import EffectLibrary
from symjax.sim.primitives import PRIMITIVES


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

    return jax.jit(jax.vmap(one))


# Rows per call of the IK when the rows of several groups share calls. XLA's vmapped IK rounds a
# row the same in every call of 2 to 64 rows, differently alone or in a call of 128 (split over
# threads; measured on a 2-core CPU): a group's rows padded to its own power-of-two size, as
# each scene's batch was, thus get the same values in padded chunks of 32, save a group of one
# or of more than 32 rows, which keeps a call of its own.
IK_CHUNK = 32


def _pow2(n: int) -> int:
    return 1 << max(n - 1, 0).bit_length()


@dataclasses.dataclass(frozen=True)
class IkController:
    """Executes action symbols as their exploration primitives, with the controller interface of
    the CNMP's `Controller.trajectory`; half_extent [3] (m): the object's, or None when each
    call gives every row's (`execute_jobs` does: `needs_shape`)."""

    table: ActionTable
    half_extent: np.ndarray | None
    sim: SimConfig
    needs_shape = True  # execute_jobs passes each row's half extents and job

    def trajectory(self, z_o, z_a, p0, theta0_raw=None, half_extent=None, groups=None):
        """Joint trajectories [n, T, 7] of symbols z_a [n] from object positions p0 [n, 3] of
        objects of half extents half_extent [n, 3] or [3] (default: the controller's); z_o and
        the start pose are those of the data (every primitive starts at home). groups [n]: the
        batch each row belongs to (default: one); every row comes out as in a call of its
        group's rows alone, padded to a power of two."""
        import jax.numpy as jnp

        z_a = np.atleast_1d(np.asarray(z_a, int))
        n = len(z_a)
        half = self.half_extent if half_extent is None else half_extent
        t = self.table
        args = (
            np.broadcast_to(np.asarray(p0, np.float32), (n, 3)),
            np.broadcast_to(np.asarray(half, np.float32), (n, 3)),
            t.primitive[z_a],
            t.direction[z_a].astype(np.float32),
            t.lift[z_a].astype(np.float32),
        )
        groups = np.zeros(n, int) if groups is None else np.asarray(groups)
        _, where, counts = np.unique(groups, return_inverse=True, return_counts=True)
        size = counts[where]  # per row, its group's size
        alone = (size == 1) | (size > IK_CHUNK)
        calls = [(np.nonzero(groups == g)[0], None) for g in dict.fromkeys(groups[alone])]
        shared = np.nonzero(~alone)[0]
        calls += [(shared[lo : lo + IK_CHUNK], IK_CHUNK) for lo in range(0, len(shared), IK_CHUNK)]
        fn = _trajectories(self.sim)
        out = np.zeros((n, self.sim.T, 7), np.float32)
        for rows, width in calls:
            pad = (width or _pow2(len(rows))) - len(rows)
            x = [jnp.asarray(np.pad(a[rows], [(0, pad)] + [(0, 0)] * (a.ndim - 1), "edge"))
                 for a in args]  # fmt: skip
            out[rows] = np.asarray(fn(*x), np.float32)[: len(rows)]
        return out
