"""Blocked evaluation of elementwise solvers, and padded concrete calls.

A vectorised root finder runs its loop until the slowest element of the batch has converged, so
a large batch pays the worst iteration count for every point (and streams large intermediates
through memory). :func:`chunked` evaluates an elementwise function in blocks of ``chunk``
points with ``lax.map``: each block stops on its own, intermediates stay cache-sized, and the
result is identical to the unblocked call. Composes with jit, vmap and autodiff. Batches of at
most ``chunk`` points (every scalar or small call) are evaluated directly, without the blocking.

:func:`bucketed` runs a jitted core on concrete inputs padded to a few batch lengths. It prepares
and cuts the arrays with numpy on the host, so a concrete call compiles exactly the programs of
its cores (no small eager programs for broadcasting, padding and slicing), inside
:func:`jaxcouette.cache.guard`.
"""
from __future__ import annotations

import math

import jax
import numpy as np
from jax import lax

from . import cache

CHUNK = 64


def chunked(fn, args, chunk=CHUNK):
    """``fn(*args)`` for elementwise ``fn`` over the broadcast ``args``, in blocks of ``chunk``."""
    import jax.numpy as jnp

    args = jnp.broadcast_arrays(*(jnp.asarray(x) for x in args))
    shape = args[0].shape
    n = math.prod(shape)
    if n <= chunk:
        return fn(*args)
    m = -(-n // chunk)
    pad = m * chunk - n
    flat = [jnp.ravel(x) for x in args]
    if pad:
        flat = [jnp.concatenate([x, jnp.broadcast_to(x[-1], (pad,))]) for x in flat]
    out = lax.map(lambda blk: fn(*blk), tuple(x.reshape(m, chunk) for x in flat))
    return jax.tree_util.tree_map(lambda y: y.reshape((m * chunk,) + y.shape[2:])[:n].reshape(shape + y.shape[2:]), out)


def bucket_size(n: int) -> int:
    """Padded batch length for ``n`` points: 8, 64, then 64·2^k (at most 2× waste)."""
    if n <= 8:
        return 8
    if n <= CHUNK:
        return CHUNK
    m = -(-n // CHUNK)
    return CHUNK * (1 << (m - 1).bit_length())


def host(x):
    """A concrete value as a float64 numpy array (no device program)."""
    return np.asarray(x, dtype=np.float64)


def bucketed(core, arrays, *static):
    """Call the jitted ``core(*arrays, *static)`` on concrete inputs padded to a bucket size.

    Plain (non-traced) calls with different batch lengths then share a few compiled programs
    instead of compiling one per length. The padding repeats the last point; outputs are cut
    back on the host and reshaped to the broadcast shape of ``arrays`` (device arrays).
    """
    arrays = [host(x) for x in arrays]
    shape = np.broadcast_shapes(*(x.shape for x in arrays))
    n = math.prod(shape)
    nb = bucket_size(n)
    if n == 0:  # empty batch: empty outputs of the right structure, nothing computed
        spec = jax.ShapeDtypeStruct((nb,), np.float64)
        out = jax.eval_shape(lambda *xs: core(*xs, *static), *([spec] * len(arrays)))
        return jax.tree_util.tree_map(lambda y: jax.device_put(np.zeros(shape + y.shape[1:], y.dtype)), out)
    flat = [np.broadcast_to(x, shape).ravel() for x in arrays]
    if nb > n:
        flat = [np.concatenate([x, np.full(nb - n, x[-1])]) for x in flat]
    with cache.guard():
        out = core(*flat, *static)
        out = jax.tree_util.tree_map(np.asarray, out)
    return jax.tree_util.tree_map(lambda y: jax.device_put(y[:n].reshape(shape + y.shape[1:])), out)


def lift_to(x, ref):
    """``x`` with a trailing axis added when ``ref`` carries one more (e.g. a grid of trial points)."""
    return x[..., None] if jax.numpy.ndim(ref) > jax.numpy.ndim(x) else x
