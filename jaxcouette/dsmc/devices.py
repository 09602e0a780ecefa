r"""Devices of a DSMC run: which devices, how the ensemble members are laid over them, and the
plumbing for runs over several processes (``jax.distributed``).

The members of an ensemble never communicate: the time loop (:mod:`~jaxcouette.dsmc.run`) maps
them over a one-axis mesh ``("ensemble",)`` with ``shard_map``, each device running its members'
share of the one compiled program. When the number of members is not a multiple of the devices,
copies of the last member fill the last device and are dropped from the results. With devices of
several processes every process holds all members on the host; :func:`to_global` gives the
global arrays the program runs on, :func:`to_host` gathers results back (a collective).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._validate import scalar
from .params import Params

__all__ = ["resolve_devices", "mesh", "spans_processes", "to_global", "to_host", "device_params"]


def resolve_devices(devices, E):
    """The devices of a run of ``E`` members: None (the default device), a number of devices,
    ``"all"``, or a list of devices; never more devices than members (the rest would only run
    copies). ValueError naming ``devices`` for anything else."""
    if devices is None:
        return (jax.devices()[0],)
    if isinstance(devices, str):
        if devices != "all":
            raise ValueError(f"devices must be None, a number of devices, 'all' or a list of devices; got {devices!r}")
        devices = jax.devices()
    if isinstance(devices, (int, np.integer)) and not isinstance(devices, bool):
        avail = jax.devices()
        scalar("devices", int(devices), 1, len(avail), integer=True)
        devices = avail[:int(devices)]
    devices = tuple(devices)
    if not devices:
        raise ValueError("devices: an empty list of devices")
    return devices[:max(1, E)]


def mesh(devices):
    """The one-axis mesh ``("ensemble",)`` over ``devices``."""
    return jax.sharding.Mesh(np.asarray(devices, dtype=object), ("ensemble",))


def spans_processes(devices) -> bool:
    """Whether ``devices`` include devices of other processes (``jax.distributed``)."""
    return any(d.process_index != jax.process_index() for d in devices)


def to_global(tree, devices):
    """Several processes: host-local arrays holding *every* member -> global arrays split over
    ``devices`` along the member axis, padded to a multiple of the devices with copies of the last
    member (each process keeps only its devices' members). Global arrays pass unchanged."""
    sharding = jax.sharding.NamedSharding(mesh(devices), jax.sharding.PartitionSpec("ensemble"))
    D = len(devices)

    def put(x):
        if isinstance(x, jax.Array) and not x.is_fully_addressable:
            return x
        if isinstance(x, jax.Array) and jnp.issubdtype(x.dtype, jax.dtypes.prng_key):
            return jax.random.wrap_key_data(put(jax.random.key_data(x)))
        a = np.asarray(x)
        pad = (-a.shape[0]) % D
        if pad:
            a = np.concatenate([a, a[np.full(pad, a.shape[0] - 1)]], axis=0)
        return jax.make_array_from_callback(a.shape, sharding, lambda idx: a[idx])

    return jax.tree_util.tree_map(put, tree)


def to_host(x, E):
    """numpy copy of the first ``E`` members of ``x``, gathered from every process when ``x``
    spans several (a collective: every process calls it)."""
    if isinstance(x, jax.Array) and not x.is_fully_addressable:
        from jax.experimental import multihost_utils

        if jnp.issubdtype(x.dtype, jax.dtypes.prng_key):
            return jax.random.wrap_key_data(jnp.asarray(to_host(jax.random.key_data(x), E)))
        x = multihost_utils.process_allgather(x, tiled=True)
    return np.asarray(x)[:E]


def device_params(params: Params):
    """(E, params with a leading member axis as jax arrays) of checked numpy params."""
    lead = len(params.ensemble_shape)
    E = params.ensemble_shape[0] if lead else 1
    return E, Params(*(jnp.asarray(np.reshape(v, (E,) + np.shape(v)[lead:])) for v in params))
