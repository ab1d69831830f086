"""Several devices: a one-axis `jax.sharding.Mesh` over a batch (the points of a grid tile, the
starts of an optimisation, the scenes of a sweep).

JAX's own machinery does the work: the batch is placed (`jax.device_put`) or constrained
(`jax.lax.with_sharding_constraint`) with a `NamedSharding` over the mesh, and XLA's SPMD
partitioner splits the jit-compiled computation; nothing is hand-scattered. On one device every
helper here is the identity, so the single-device path is unchanged.
"""

from collections.abc import Sequence

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

AXIS = "batch"


def batch_sharding(devices: Sequence[jax.Device] | None = None) -> NamedSharding | None:
    """A sharding of a leading batch axis over `devices` (default: this process's devices,
    `jax.local_devices()`: under `jax.distributed` each process shares out its own work, see
    `stream_grid(part=...)`); None when there is only one device."""
    devices = list(jax.local_devices() if devices is None else devices)
    if not devices:
        raise ValueError("devices: need at least one device")
    if len(devices) == 1:
        return None
    return NamedSharding(Mesh(np.array(devices), (AXIS,)), PartitionSpec(AXIS))


def shard_count(sharding: NamedSharding | None) -> int:
    """How many pieces the batch is split into (1 without a sharding)."""
    return 1 if sharding is None else sharding.mesh.size


def place(tree, sharding: NamedSharding | None):
    """Put every array of `tree` whose leading axis divides evenly with that axis split over the
    mesh; the others (scalars, odd sizes) are replicated. Identity without a sharding."""
    if sharding is None:
        return tree
    n = sharding.mesh.size
    replicated = NamedSharding(sharding.mesh, PartitionSpec())

    def put(a):
        a = jax.numpy.asarray(a)
        return jax.device_put(a, sharding if a.ndim and a.shape[0] % n == 0 else replicated)

    return jax.tree.map(put, tree)


def constrain(x, sharding: NamedSharding | None):
    """Inside jit: ask XLA to split `x` along its leading axis over the mesh."""
    if sharding is None:
        return x
    spec = PartitionSpec(AXIS, *([None] * (x.ndim - 1)))
    return jax.lax.with_sharding_constraint(x, NamedSharding(sharding.mesh, spec))
