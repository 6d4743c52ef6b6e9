"""A vmapped batch function split over the XLA host devices, each device running its slice on its own.

Left to jit's automatic partitioning, a vmapped `mjx.step` synchronises the devices inside every step:
the constraint solver's batched while_loop asks "is any variant still iterating?" over the whole batch,
an all-reduce and a rendezvous of both devices per step (the profile in benchmarks/profile_engine.py).
Under `jax.shard_map` each device loops over its own slice and never waits for the other; the
per-variant arithmetic is the same (a batched while_loop leaves a converged variant's values as they
are, however many more iterations its neighbours take). A batch that does not divide by the devices is
padded with copies of its last variant, sliced off the outputs, instead of falling back to one device.

Each device runs a large slice as consecutive sub-batches of at most `sub_batch` variants (`lax.map`
over them): a vmapped step streams every array of its batch through memory once per operation, so
past the caches a larger batch runs slower per variant (MJX at 8192 variants ran at 0.6x its rate at
1024); sub-batches keep each operation's arrays in cache and cost nothing to compile.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from mjx_model import aot

AXIS = "batch"


def _is_none(x: Any) -> bool:
    return x is None


def _leaves_axes(tree: Any, in_axes: Any) -> Any:
    """`in_axes` (a prefix of `tree`: 0 or None) broadcast to one entry per leaf of `tree`."""
    return jax.tree.map(lambda a, t: jax.tree.map(lambda _: a, t), in_axes, tree, is_leaf=_is_none)


def _pairs(tree: Any, axes: Any) -> list[tuple[Any, Any]]:
    """(leaf, axis) pairs of a tree and its per-leaf axes."""
    out = []
    jax.tree.map(lambda x, k: out.append((x, k)), tree, axes, is_leaf=_is_none)
    return out


def _pad(x: Any, axis: Any, n_pad: int) -> Any:
    """x with its leading axis extended to n_pad by repeating its last entry (batched leaves only)."""
    if axis is None or not hasattr(x, "shape") or x.shape[0] == n_pad:
        return x
    x = np.asarray(x)
    return np.concatenate([x, np.repeat(x[-1:], n_pad - x.shape[0], axis=0)])


def in_sub_batches(fn: Callable, in_axes: tuple, sub_batch: int | None) -> Callable:
    """fn over its batch as consecutive equal sub-batches of at most `sub_batch` (None: all at once);
    the batch is padded to whole sub-batches with copies of its last variant, sliced off the outputs."""

    def run(*args):
        pairs = [p for a, ax in zip(args, in_axes, strict=True) for p in _pairs(a, _leaves_axes(a, ax))]
        flat, tree = jax.tree.flatten(args, is_leaf=_is_none)  # in _pairs' order
        batched = [i for i, (_, k) in enumerate(pairs) if k == 0]
        n = flat[batched[0]].shape[0]
        parts = 1 if sub_batch is None else -(-n // sub_batch)
        if parts <= 1:
            return fn(*args)
        size = -(-n // parts)

        def split(x):
            x = jnp.concatenate([x, jnp.repeat(x[-1:], parts * size - n, axis=0)]) if parts * size > n else x
            return x.reshape((parts, size) + x.shape[1:])

        def one(part):
            leaves = list(flat)
            for i, x in zip(batched, part, strict=True):
                leaves[i] = x
            return fn(*jax.tree.unflatten(tree, leaves))

        out = jax.lax.map(one, [split(flat[i]) for i in batched])
        return jax.tree.map(lambda y: y.reshape((parts * size,) + y.shape[2:])[:n], out)

    return run


def batch_jit(
    fn: Callable,
    in_axes: tuple,
    n_devices: int,
    cache_key: str | None = None,
    sub_batch: int | None = None,
    compiler_options: dict[str, Any] | None = None,
) -> Callable:
    """jit(fn) run as one independent slice of the batch per device; outputs have fn's batch size.

    Args:
      fn: a vmapped function whose every output has the batch as its leading axis.
      in_axes: per argument, a prefix pytree of 0 (batched on the leading axis) or None (shared).
      n_devices: the host devices to split over; 1 gives plain jax.jit.
      cache_key: when given, the traced function is saved and reloaded by `aot.call_cached` under it.
      sub_batch: the most variants a device runs at once (`in_sub_batches`); None: its whole slice.
      compiler_options: XLA options for this function's compile (jax.jit's), None for XLA's defaults.

    Returns:
      A callable taking fn's arguments (any batch size) and returning fn's outputs for that batch.
    """
    fn = in_sub_batches(fn, in_axes, sub_batch)
    if n_devices <= 1:
        return aot.jit(fn, cache_key, compiler_options)
    mesh = Mesh(np.array(jax.devices()[:n_devices]), (AXIS,))
    split, whole = PartitionSpec(AXIS), PartitionSpec()
    specs = tuple(
        jax.tree.map(lambda a: whole if a is None else split, axes, is_leaf=_is_none) for axes in in_axes
    )
    mapped = jax.shard_map(fn, mesh=mesh, in_specs=specs, out_specs=split, check_vma=False)
    mapped = aot.jit(mapped, cache_key, compiler_options)

    def call(*args):
        axes = [_leaves_axes(a, ax) for a, ax in zip(args, in_axes, strict=True)]
        sizes = {x.shape[0] for a, ax in zip(args, axes, strict=True) for x, k in _pairs(a, ax) if k == 0}
        (n,) = sizes  # one batch size
        n_pad = -(-n // n_devices) * n_devices

        def put(x, k):
            if not hasattr(x, "shape"):
                return x
            # From host memory: device_put splits a numpy array without compiling a slice per shape,
            # as it would for an array already on a device (a second's compile per field on 2 cores).
            x = _pad(x, k, n_pad) if isinstance(x, jax.core.Tracer) else np.asarray(_pad(x, k, n_pad))
            return jax.device_put(x, NamedSharding(mesh, whole if k is None else split))

        placed = [jax.tree.map(put, a, ax, is_leaf=_is_none) for a, ax in zip(args, axes, strict=True)]
        out = mapped(*placed)
        return out if n_pad == n else jax.tree.map(lambda x: x[:n], out)

    return call
