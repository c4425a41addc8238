"""Where a batch runs: device selection, the frames' split over devices, CPU cores as devices.

With several devices (``use_cpu_cores()`` on a CPU, or GPUs), ``solve_batch`` gives every
device a contiguous share of the frames: each runs its own work pool and its own finalize
inside one ``shard_map``, and the devices never communicate, so the answer is the same as
on one device, bit for bit.
"""
from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import PartitionSpec as P

#: The mesh axis ``solve_batch`` shards its frames over.
FRAME_AXIS = "frames"


def use_cpu_cores(count: int | None = None) -> int:
    """Make JAX's CPU backend show ``count`` devices (default: the cores this process may
    use), so that ``solve_batch`` runs one work pool per core. JAX's CPU backend is one
    device by default, and one GA program keeps about one core busy (docs/performance.md,
    "Devices"). It must run before JAX's first operation (right after ``import jax``): it
    sets ``jax_num_cpu_devices``, which JAX reads when it starts its backends. Returns the
    count.

    Raises:
      ValueError: a count that is not a positive integer.
      RuntimeError: JAX has already started.
    """
    if count is None:
        count = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if not isinstance(count, int) or isinstance(count, bool) or count < 1:
        raise ValueError(f"count must be a positive integer, got {count!r}")
    try:
        jax.config.update("jax_num_cpu_devices", count)
    except RuntimeError as err:
        raise RuntimeError("use_cpu_cores must run before JAX's first operation "
                           f"(JAX says: {err})") from None
    return count


def frame_devices(devices, n: int) -> list:
    """The devices ``solve_batch`` splits n frames over (at most n of them).

    ``devices``: None (every local device of the default backend: on a CPU, JAX shows one
    unless ``jax_num_cpu_devices`` was set before it started), an int (the first that many
    local devices), one device, or a sequence of distinct devices of one platform.
    """
    if devices is None:
        devices = jax.local_devices()
    elif isinstance(devices, jax.Device):
        devices = [devices]
    elif isinstance(devices, (int, np.integer)) and not isinstance(devices, (bool, np.bool_)):
        local = jax.local_devices()
        if not 1 <= devices <= len(local):
            raise ValueError(f"devices={devices}: there are {len(local)} local devices")
        devices = local[: int(devices)]
    else:
        try:
            devices = list(devices)
        except TypeError:
            devices = None
        if not devices or not all(isinstance(d, jax.Device) for d in devices):
            raise ValueError("devices must be None, a positive int, a jax device or a sequence of jax devices")
        if len(set(devices)) != len(devices):
            raise ValueError(f"devices has duplicates: {devices}")
        if len({d.platform for d in devices}) > 1:
            raise ValueError(f"devices of one platform only, got {sorted({d.platform for d in devices})}")
    return devices[: max(1, min(len(devices), n))]


def frame_mesh(devices: list):
    """The 1-D mesh ``solve_batch`` shards its frames over, or None for one device."""
    return None if len(devices) == 1 else jax.sharding.Mesh(np.array(devices), (FRAME_AXIS,))


def frame_specs(tree):
    """shard_map specs of per-frame arguments: arrays split by frames, 0-d ones shared."""
    return jax.tree_util.tree_map(lambda v: P(FRAME_AXIS) if jnp.ndim(v) > 0 else P(), tree)


def pad_frames(x, total: int):
    """x (host or device array, leading frame axis) on the host, its last frame repeated to
    ``total`` frames. (Device arrays are copied to the host: split over a mesh from there,
    they go to the devices without the small resharding programs JAX would compile.)"""
    x = np.asarray(x)
    return x if x.shape[0] == total else np.concatenate([x, np.repeat(x[-1:], total - x.shape[0], 0)])
