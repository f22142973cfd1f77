"""JAX devices: a 1-D mesh (axis "data") that shards a batch axis, and XLA's on-disk cache."""

from __future__ import annotations

import os

import jax
import numpy as np
from jax.experimental import multihost_utils
from jax.sharding import AxisType, Mesh, NamedSharding, PartitionSpec

AXIS = "data"


class DeviceError(ValueError):
    """More devices asked for than JAX sees, or a count below 1; the message says which."""


def make_mesh(n_devices: int | None = None) -> Mesh:
    """The first n_devices of jax.devices() (all when None; across every host once
    jax.distributed.initialize() has run) as a 1-D mesh with the axis "data"."""
    devices = jax.devices()
    n = len(devices) if n_devices is None else int(n_devices)
    if n < 1:
        raise DeviceError(f"--devices must be at least 1, got {n}")
    if n > len(devices):
        kinds = sorted({d.platform for d in devices})
        raise DeviceError(
            f"--devices {n} asks for more JAX devices than are visible: {len(devices)} "
            f"({', '.join(kinds)}). On CPU, XLA_FLAGS=--xla_force_host_platform_device_count=N "
            "(set before jax is imported) makes N host devices."
        )
    # Auto axes: XLA's sharding propagation places what the constraints below leave open
    return Mesh(np.asarray(devices[:n]), (AXIS,), axis_types=(AxisType.Auto,))


def is_sharded(mesh: Mesh | None) -> bool:
    """True when there is more than one device to spread work over."""
    return mesh is not None and mesh.size > 1


def batch_sharding(mesh: Mesh) -> NamedSharding:
    """Leading axis split over "data", other axes whole."""
    return NamedSharding(mesh, PartitionSpec(AXIS))


def replicate(tree, mesh: Mesh | None):
    """A full copy of every leaf on every device of the mesh; unchanged without a sharded mesh."""
    if not is_sharded(mesh):
        return tree
    return jax.device_put(tree, NamedSharding(mesh, PartitionSpec()))


def constrain_batch(tree, mesh: Mesh | None):
    """Inside jit: ask XLA to split the leading (batch) axis of every leaf over "data". Under
    vmap the mapped axis stays whole, so the constraint applies to the per-example batch axis.
    With one device or no mesh: the identity (the single-device program is left as it was)."""
    if not is_sharded(mesh):
        return tree
    return jax.lax.with_sharding_constraint(tree, batch_sharding(mesh))


def pad_batch(tree, multiple: int) -> tuple[object, int]:
    """Pad the leading axis of every leaf (numpy, same length n) to a multiple of `multiple` by
    repeating the last row, so padding rows are valid inputs. -> (padded tree, n)."""
    leaves = jax.tree.leaves(tree)
    n = leaves[0].shape[0]
    pad = (-n) % multiple
    if pad == 0:
        return tree, n
    return jax.tree.map(lambda a: np.concatenate([a, np.repeat(a[-1:], pad, axis=0)]), tree), n


def shard_batch(tree, mesh: Mesh) -> tuple[object, int]:
    """Host arrays [n, ...] -> arrays [n + pad, ...] split over "data" (padded to a multiple of
    the device count), and n (the outputs' first n rows are the real ones)."""
    padded, n = pad_batch(tree, mesh.size)
    return jax.device_put(padded, batch_sharding(mesh)), n


def to_host(tree):
    """Device arrays -> numpy; a sharded array spanning several hosts is gathered first."""

    def one(a):
        if isinstance(a, jax.Array) and not a.is_fully_addressable:
            return np.asarray(multihost_utils.process_allgather(a, tiled=True))
        return np.asarray(a)

    return jax.tree.map(one, tree)


def use_compilation_cache() -> str | None:
    """Keeps XLA's compiled programs on disk (JAX's persistent cache), so a second run on the same
    machine skips the compiles: an MJX rollout's first call on the 2-core CPU drops from 32 s to
    8 s (tracing is what remains). SYMJAX_XLA_CACHE names the folder; "off" switches it off;
    a JAX_COMPILATION_CACHE_DIR set by the user wins. Returns the folder used."""
    where = os.environ.get("SYMJAX_XLA_CACHE", "")
    if where == "off":
        return None
    if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return os.environ["JAX_COMPILATION_CACHE_DIR"]
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    where = where or os.path.join(base, "symjax", "xla")
    jax.config.update("jax_compilation_cache_dir", where)
    return where
