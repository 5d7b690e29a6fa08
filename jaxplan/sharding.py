"""Spreading a batch (seeds, tasks, rollout candidates) over several devices.

jaxplan's batched calls are data parallel along one leading axis. ``batch_mesh()`` makes a 1-D
device mesh over all local devices (or the devices given), and ``shard_leading`` lays a pytree's
leading axis over it with a ``NamedSharding``; the jitted function then runs its part of the
batch on every device (XLA's SPMD partitioner propagates the sharding through ``vmap``), and the
results are the same as on one device. A batch that does not divide evenly is padded by
repeating its last element, and the padding is dropped from the results.

Several hosts: call ``jax.distributed.initialize()`` first (each host then sees the global
device list in ``jax.devices()``); pass ``jax.devices()`` to ``batch_mesh``.
On a CPU, several host devices are made with
``XLA_FLAGS=--xla_force_host_platform_device_count=4`` (set before JAX starts).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from .errors import ConfigurationError

BATCH_AXIS = "batch"
"""Name of the mesh axis the leading batch axis is sharded over."""


def batch_mesh(devices: Sequence[jax.Device] | None = None) -> Mesh:
    """A 1-D mesh named ``BATCH_AXIS`` over ``devices`` (default: all local devices)."""
    devices = list(jax.local_devices() if devices is None else devices)
    if not devices:
        raise ConfigurationError("a batch mesh needs at least one device")
    return Mesh(np.array(devices), (BATCH_AXIS,))


def _pad_leading(x, size: int):
    count = x.shape[0]
    if count == size:
        return x
    pad = jnp.repeat(x[-1:], size - count, axis=0)
    return jnp.concatenate([x, pad], axis=0)


def shard_leading(tree, mesh: Mesh, size: int | None = None):
    """Every leaf's leading axis padded to ``size`` (default: the batch rounded up to a multiple
    of the mesh size) and sharded over the mesh; returns (sharded tree, original batch size)."""
    leaves = jax.tree_util.tree_leaves(tree)
    if not leaves:
        raise ConfigurationError("nothing to shard: the batch has no arrays")
    counts = {int(np.shape(leaf)[0]) for leaf in leaves}
    if len(counts) != 1:
        raise ConfigurationError(
            f"every array of a batch must have the same leading size; got {sorted(counts)}"
        )
    count = counts.pop()
    devices = mesh.devices.size
    size = size or -(-count // devices) * devices
    sharding = NamedSharding(mesh, PartitionSpec(BATCH_AXIS))
    sharded = jax.tree_util.tree_map(
        lambda x: jax.device_put(_pad_leading(jnp.asarray(x), size), sharding), tree
    )
    return sharded, count


def replicate(tree, mesh: Mesh):
    """Every leaf placed whole on every device of the mesh."""
    sharding = NamedSharding(mesh, PartitionSpec())
    return jax.tree_util.tree_map(lambda x: jax.device_put(x, sharding), tree)


def map_sharded(
    fn: Callable, replicated: tuple, batched: tuple, mesh: Mesh | None = None, static: tuple = ()
):
    """``fn(*replicated, *batched, *static)`` with the batched arguments' leading axis sharded
    over ``mesh`` (default: all local devices) and the replicated ones copied to every device;
    the result's leading axis is unpadded back to the batch size. ``fn`` must be jitted and
    map over the leading axis (e.g. ``jax.jit(jax.vmap(...))``)."""
    mesh = mesh or batch_mesh()
    if mesh.devices.size == 1:
        return fn(*replicated, *batched, *static)
    sharded, count = shard_leading(batched, mesh)
    result = fn(*replicate(replicated, mesh), *sharded, *static)
    return jax.tree_util.tree_map(lambda x: x[:count], result)
