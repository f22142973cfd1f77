"""Several scenes as one MJX model (arrays that differ stacked), so one compiled rollout serves all.

Scenes whose MJX models have the same structure (geom types, contact pairs, sizes, every static
numpy field) and differ only in traced arrays (sizes, masses, inertias of the object) share one
compiled rollout: each differing array is stacked along a new leading axis and every scene of a
batch picks its own row with `select`. The cube and the three blocks are such a group; the ball (a
sphere, not a box) is a group of its own. Static fields that only name things (`names`,
`name_*adr`, `_sizes`) and the height-field bounds of a model without height fields are taken from
the first scene, since nothing in a step reads them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import jax
import numpy as np
from mujoco import mjx

_NAME_FIELDS = ("names", "_sizes")  # plus every name_*adr


def _normalised(mx, first):
    """mx with the fields that only name things (and unused height-field bounds) set from
    `first`."""
    names = {f.name for f in dataclasses.fields(mx) if f.name.startswith("name_")}
    repl = {k: getattr(first, k) for k in names | set(_NAME_FIELDS)}
    impl = mx._impl
    if hasattr(impl, "geom_rbound_hfield") and not np.any(np.asarray(mx.geom_type) == 1):
        repl["_impl"] = impl.replace(geom_rbound_hfield=first._impl.geom_rbound_hfield)
    return mx.replace(**repl)


def groups(mxs: Sequence[mjx.Model]) -> list[list[int]]:
    """Indices of `mxs` (MJX models) partitioned into runs that can share one compiled rollout,
    in first-seen order."""
    out: list[tuple[mjx.Model, list[int]]] = []
    for i, mx in enumerate(mxs):
        for first, members in out:
            if _compatible(_normalised(mx, mxs[members[0]]), first):
                members.append(i)
                break
        else:
            out.append((mx, [i]))
    return [members for _, members in out]


def _compatible(a, b) -> bool:
    la, ta = jax.tree_util.tree_flatten(a)
    lb, tb = jax.tree_util.tree_flatten(b)
    if ta != tb:
        return False
    return all(x.shape == y.shape and x.dtype == y.dtype for x, y in zip(la, lb, strict=True))


def stack(mxs: Sequence):
    """One model from compatible `mxs` -> (model whose differing leaves carry a leading
    [len(mxs)] axis, matching pytree of bools: which leaves are stacked)."""
    first = mxs[0]
    norm = [_normalised(mx, first) for mx in mxs]
    for i, mx in enumerate(norm[1:], 1):
        if not _compatible(mx, first):
            raise ValueError(f"model {i} differs from model 0 in structure; use groups() first")
    leaves = [jax.tree_util.tree_flatten(mx)[0] for mx in norm]
    treedef = jax.tree_util.tree_structure(first)
    out, stacked = [], []
    for column in zip(*leaves, strict=True):
        same = all(np.array_equal(np.asarray(column[0]), np.asarray(x)) for x in column[1:])
        out.append(column[0] if same else jax.numpy.stack(column))
        stacked.append(not same)
    return jax.tree_util.tree_unflatten(treedef, out), jax.tree_util.tree_unflatten(
        treedef, stacked
    )


def select(model, stacked, i):
    """The model of scene i (may be traced) from `stack`'s output."""
    return jax.tree_util.tree_map(lambda x, s: x[i] if s else x, model, stacked)
