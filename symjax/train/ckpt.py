"""Restoring orbax checkpoints written on another device or by another optax/orbax version."""

from __future__ import annotations

import logging
from pathlib import Path

import jax
import numpy as np
import orbax.checkpoint as ocp

from symjax.io import write_npz


class CheckpointError(ValueError):
    """A checkpoint that does not hold what the caller's template describes."""


def _name(k) -> str:
    for attr in ("key", "name", "idx"):
        if hasattr(k, attr):
            return str(getattr(k, attr))
    return str(k)


def _by_path(tree) -> dict[str, object]:
    """Leaves keyed by their path spelled as 'a/0/count': a namedtuple field, a dict key and an
    nnx attribute of one name read the same, so trees saved as lists and dicts still match."""
    leaves = jax.tree_util.tree_flatten_with_path(tree)[0]
    return {"/".join(_name(k) for k in path): leaf for path, leaf in leaves}


def saved_tree(directory: str | Path, step: int):
    """The item metadata (a tree of array and scalar metadata) of checkpoint `step` in a
    CheckpointManager directory."""
    path = (Path(directory) / str(step) / "default").resolve()
    # orbax looks for the step's own metadata file one level down and warns that it is absent;
    # the item metadata it returns is complete
    quiet = _DropMessage("Metadata file does not exist")
    log = logging.getLogger("absl")
    log.addFilter(quiet)
    try:
        return ocp.StandardCheckpointer().metadata(path).item_metadata
    finally:
        log.removeFilter(quiet)


class _DropMessage(logging.Filter):
    def __init__(self, text: str) -> None:
        super().__init__()
        self.text = text

    def filter(self, record: logging.LogRecord) -> bool:
        return self.text not in record.getMessage()


def restore(mgr: ocp.CheckpointManager, step: int, template: dict) -> dict:
    """Checkpoint `step` of `mgr` in the structure of `template` (a dict of trees of arrays,
    shapes or Python scalars; the checkpoint may hold more top-level keys).

    The checkpoint is read in the structure it was saved in, every array onto this process's
    first device (the writer may have been a GPU), and its leaves are then matched to the
    template's by path: empty optimizer states spelled differently by another optax version
    (`EmptyState()` or None) have no leaves and so do not matter. A template leaf that is a
    sharded jax.Array gets its sharding back (replicated training state). Raises CheckpointError
    naming the first leaf that is missing or has another shape.
    """
    meta = saved_tree(mgr.directory, step)
    missing = [k for k in template if k not in meta]
    if missing:
        raise CheckpointError(f"{mgr.directory}/{step}: checkpoint lacks {missing}")
    here = jax.sharding.SingleDeviceSharding(jax.devices()[0])
    read = {
        k: jax.tree.map(lambda m: jax.ShapeDtypeStruct(tuple(m.shape), m.dtype, sharding=here), v)
        for k, v in meta.items()  # all of it: this orbax restores no subset
    }
    state = mgr.restore(step, args=ocp.args.StandardRestore(read))
    return {k: _conform(v, state[k], f"{mgr.directory}/{step}: {k}") for k, v in template.items()}


def _conform(template, saved, where: str):
    got = _by_path(saved)
    paths, treedef = jax.tree_util.tree_flatten_with_path(template)
    out = []
    for path, t in paths:
        name = "/".join(_name(k) for k in path)
        if name not in got:
            raise CheckpointError(f"{where}: the checkpoint has no {name!r} (another model?)")
        a = got[name]
        if np.shape(a) != np.shape(t):
            raise CheckpointError(
                f"{where}: {name!r} is {list(np.shape(a))} in the checkpoint, "
                f"{list(np.shape(t))} here (another config?)"
            )
        if isinstance(t, jax.Array) and not isinstance(
            t.sharding, jax.sharding.SingleDeviceSharding
        ):
            a = jax.device_put(a, t.sharding)
        elif isinstance(t, (int, float)) and not isinstance(t, bool):
            a = type(t)(np.asarray(a))
        elif isinstance(t, np.ndarray):
            a = np.asarray(a)
        out.append(a)
    return jax.tree_util.tree_unflatten(treedef, out)


def save_arrays(path: str | Path, tree) -> Path:
    """A tree of arrays as one .npz (no pickle), each leaf under its path ('a/0/b'); atomic."""
    return write_npz(path, **{k: np.asarray(v) for k, v in _by_path(tree).items()})


def load_arrays(path: str | Path, template):
    """The arrays of `save_arrays` in the structure of `template` (matched by path, shapes
    checked: CheckpointError names the first leaf that is missing or differs)."""
    try:
        with np.load(Path(path), allow_pickle=False) as f:
            saved = {k: f[k] for k in f.files}
    except FileNotFoundError:
        raise CheckpointError(f"{path}: no such file") from None
    except Exception as exc:  # a damaged zip
        raise CheckpointError(f"{path}: unreadable ({exc})") from None
    return _conform(template, saved, str(path))
