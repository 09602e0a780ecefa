r"""The DSMC time loop: ensembles, devices, checkpoints (restart files), results.

:func:`simulate` runs a :class:`~.scene.Scene` with :class:`~.params.Params` — one run, or an
**ensemble** when the params carry a leading axis (members = different wall speeds, lengths, time
steps, seeds of one scene, vmapped in one program; spread over ``devices`` with ``shard_map``).
The whole run is **one compiled program** per (scene, ensemble size, table sizes, devices):
transient and sampling chunks, any chunk length, any physical values reuse it.

Schedule: ``transient`` steps, then ``blocks`` sampling blocks of ``block_len`` steps (a multiple of
``scene.sample_every``; every ``sample_every``-th step of a block samples).
The host loop calls the program on chunks of at most ``chunk_steps`` steps; the block accumulators
travel *inside* the program, so neither the chunking nor a checkpoint/resume changes a single bit
of the result (random numbers depend only on (key, step, species, event, row): see
:mod:`jaxcouette.dsmc.step`). An event table that overflowed in a chunk (more events than rows) is
detected from the returned counts; the chunk is redone from its start with larger tables and gives
exactly the numbers an unbounded table would.

Checkpoints: with ``checkpoint=PATH`` the state, the accumulators, the schedule position, the
scene, the params and the run settings are written atomically (temporary file + rename) at chunk
boundaries at most every ``checkpoint_every`` seconds; :func:`resume` continues a killed run and
ends bit-identical to the uninterrupted one.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import time
from functools import partial
from typing import NamedTuple, Optional

import jax
import jax.numpy as jnp
import numpy as np

from .._config import check_float64
from .._validate import scalar
from ..metadata import run_metadata
from .params import Params, check_params
from .histograms import carry_frame, histogram_counts, histogram_width
from .scene import Scene
from .step import (SpeciesState, State, as_key, draw_tables, grow_budgets, init_state, table_caps,
                   step_with_tables, table_budgets)

__all__ = ["SimulationResult", "simulate", "resume", "load_result", "load_checkpoint", "member_keys",
           "Checkpoint", "Throughput", "throughput", "CompileCounter", "CHECKPOINT_FORMAT"]

CHECKPOINT_FORMAT = "jaxcouette.dsmc.checkpoint/1"
RESULT_FORMAT = "jaxcouette.dsmc.result/1"
_BACKEND_COMPILE = "/jax/core/compile/backend_compile_duration"


# ------------------------------------------------------------------------------ compilations
class CompileCounter:
    """Context manager counting XLA backend compilations (``jax.monitoring`` events) in its body.

    ``with CompileCounter() as cc: ...; cc.count, cc.seconds``. Cache hits of the persistent
    compilation cache are counted too (they are program builds of this process)."""

    def __init__(self):
        self.count = 0
        self.seconds = 0.0

    def _listener(self, event, duration, **kwargs):
        if event == _BACKEND_COMPILE:
            self.count += 1
            self.seconds += duration

    def __enter__(self):
        jax.monitoring.register_event_duration_secs_listener(self._listener)
        return self

    def __exit__(self, *exc):
        jax.monitoring.unregister_event_duration_listener(self._listener)
        return False


# --------------------------------------------------------------------------- compiled program
def _mesh(devices):
    return jax.sharding.Mesh(np.asarray(devices, dtype=object), ("ensemble",))


def _member_chunk(scene, budgets, state, acc, params, n_groups, group_len, sample):
    """One member: ``n_groups`` groups of ``group_len`` steps; the last step of a group computes the
    sampled sums, added to ``acc`` when ``sample``. Blocks use groups of ``sample_every`` steps; the
    transient one group per chunk (its one discarded sampling step costs nothing). Two copies of
    the step (plain, sampling): a single copy behind a ``lax.cond`` compiled ~30 % faster but ran
    12 % slower. The particles move identically in both copies, so where the groups fall does not
    change the trajectory. Returns (state, acc, max event counts (S, 2)).

    The event tables of the *next* step are drawn at the end of each step and travel in the loop
    carry: XLA never fuses across a loop carry, so a table is materialised once per step. (An
    ``optimization_barrier`` does not guarantee this on CPU, where barriers are expanded before
    fusion: with one species, whose tables have a single consumer each, XLA fused the normal /
    exponential transform into the per-particle gather of the rows and evaluated it N times per
    step, 3-4x the cost of the whole rest of the step.) The tables depend only on (key, step), so
    the trajectory is the same bits as drawing them inside the step."""

    def draw(st):
        return draw_tables(scene, budgets, st.key, st.step)

    def advance(st, tables, smp):
        st, sums, cnt = step_with_tables(scene, params, st, tables, smp)
        return st, draw(st), sums, cnt

    def plain(i, carry):
        st, tables, mx = carry
        st, tables, _, cnt = advance(st, tables, False)
        return st, tables, jnp.maximum(mx, cnt)

    def group(g, carry):
        st, tables, acc, mx = carry
        st, tables, mx = jax.lax.fori_loop(0, group_len - 1, plain, (st, tables, mx))
        pre = st
        st, tables, sums, cnt = advance(st, tables, True)
        if scene.velocity_histograms is not None:  # opt-in: off, the program is unchanged
            sums = tuple(sums) + histogram_counts(scene, params, pre, acc[len(scene.species):])
        acc = tuple(a + jnp.where(sample, s, 0.0) for a, s in zip(acc, sums))
        return st, tables, acc, jnp.maximum(mx, cnt)

    mx0 = jnp.zeros((len(scene.species), 2), jnp.int32)
    st, _, acc, mx = jax.lax.fori_loop(0, n_groups, group, (state, draw(state), acc, mx0))
    return st, acc, mx


@partial(jax.jit, static_argnums=(0, 1, 2))
def chunk_program(scene, budgets, devices, state, acc, params, n_groups, group_len, sample):
    body = jax.vmap(partial(_member_chunk, scene, budgets), in_axes=(0, 0, 0, None, None, None))
    if len(devices) == 1:
        return body(state, acc, params, n_groups, group_len, sample)
    P = jax.sharding.PartitionSpec
    e, r = P("ensemble"), P()
    # members never communicate: no collectives, so the varying-axis checks are not needed
    sharded = jax.shard_map(body, mesh=_mesh(devices), in_specs=(e, e, e, r, r, r), out_specs=e,
                            check_vma=False)
    E = acc[0].shape[0]
    pad = (-E) % len(devices)
    if pad:  # E not a multiple of the devices: copies of the last member fill the last device
        idx = np.full(pad, E - 1)
        grow = lambda x: jnp.concatenate([x, x[idx]], axis=0)  # noqa: E731
        state, acc, params = (jax.tree_util.tree_map(grow, t) for t in (state, acc, params))
    out = sharded(state, acc, params, n_groups, group_len, sample)
    return jax.tree_util.tree_map(lambda x: x[:E], out) if pad else out


@partial(jax.jit, static_argnums=(0,))
def init_program(scene, params, keys):
    return jax.vmap(partial(init_state, scene))(params, keys)


# ------------------------------------------------------------------------------------ results
@dataclasses.dataclass
class SimulationResult:
    """Output of :func:`simulate`.

    Attributes:
        scene: the :class:`~.scene.Scene`; params: the :class:`~.params.Params` (numpy).
        columns: names of the raw moment columns (``scene.sample_columns``).
        sums: species name -> array ``ensemble_shape + (blocks, cells, columns)`` of per-block raw
            moment sums (each sampled step contributes the average of its pre- and post-collision
            sums).
        samples_per_block, steps, transient: the schedule actually run.
        wall_time: seconds of the run (compilation included); compile_time: seconds compiling.
        state: final :class:`~.step.State` (ensemble axis as params; None after :func:`load_result`).
        key_data: raw uint32 data of the member keys.
        budgets: final event-table sizes; devices: number of devices used.
        metadata: :func:`jaxcouette.metadata.run_metadata` of the run (settings, versions, machine).
    """

    scene: Scene
    params: Params
    columns: tuple
    sums: dict
    samples_per_block: int
    steps: int
    transient: int
    wall_time: float
    compile_time: float = 0.0
    state: Optional[State] = None
    key_data: Optional[np.ndarray] = None
    budgets: tuple = ()
    devices: int = 1
    metadata: dict = dataclasses.field(default_factory=dict)
    #: species -> ensemble_shape + (blocks, width) velocity-histogram counts (None unless the scene
    #: samples them, :mod:`~jaxcouette.dsmc.histograms`)
    histograms: Optional[dict] = None

    @property
    def ensemble_shape(self) -> tuple:
        return self.params.ensemble_shape

    @property
    def blocks(self) -> int:
        return next(iter(self.sums.values())).shape[-3]

    @property
    def systems(self) -> tuple:
        """The :class:`~jaxcouette.system.System` of every member (1-tuple for a single run)."""
        from .params import systems_of

        return systems_of(self.scene, self.params)

    @property
    def system(self):
        """The physical system simulated (ValueError naming what differs when ensemble members
        simulate different systems: then see :attr:`systems`)."""
        from .params import common_system

        return common_system(self.systems)

    @property
    def particle_updates(self) -> int:
        """Particle-steps of all species and members."""
        return self.scene.total_particles * self.steps * self.params.ensemble_size

    def member(self, i, *, state=True) -> "SimulationResult":
        """Member ``i`` of an ensemble result, as a single-run result (``state=False``: without the
        particle state, which only a continuation needs)."""
        if not self.ensemble_shape:
            raise ValueError("member() needs an ensemble result")
        st = None if self.state is None or not state else jax.tree_util.tree_map(lambda x: x[i], self.state)
        return dataclasses.replace(
            self, params=self.params.member(i), sums={k: v[i] for k, v in self.sums.items()},
            histograms=None if self.histograms is None else {k: v[i] for k, v in self.histograms.items()},
            state=st, key_data=None if self.key_data is None else self.key_data[i])

    def members(self, *, state=True):
        """The single-run results of the members (or ``[self]`` for a single run)."""
        if not self.ensemble_shape:
            return [self]
        return [self.member(i, state=state) for i in range(self.ensemble_shape[0])]

    def settings(self) -> dict:
        return dict(scene=self.scene.to_dict(strict=False), params=self.params.to_dict(),
                    steps=self.steps, transient=self.transient, blocks=self.blocks,
                    samples_per_block=self.samples_per_block, columns=list(self.columns),
                    budgets=list(self.budgets), devices=self.devices,
                    wall_time=self.wall_time, compile_time=self.compile_time,
                    key_data=None if self.key_data is None else np.asarray(self.key_data).tolist())

    def save(self, path) -> None:
        """Save the block sums with the settings and :func:`~jaxcouette.metadata.run_metadata`
        (JSON inside the ``.npz``). The scene is saved losslessly (ValueError for a CustomModel whose
        functions cannot be imported)."""
        self.scene.to_dict()  # lossless or refuse, before anything is written
        meta = dict(self.metadata or run_metadata(**self.settings()), format=RESULT_FORMAT)
        meta["settings"] = self.settings()
        arrays = {f"sums_{k}": np.asarray(v) for k, v in self.sums.items()}
        arrays.update({f"hist_{k}": np.asarray(v) for k, v in (self.histograms or {}).items()})
        _atomic_savez(path, metadata=np.array(json.dumps(meta)), **arrays)


def load_result(path) -> SimulationResult:
    """Load a result saved with :meth:`SimulationResult.save` (the particle state is not kept)."""
    with np.load(path, allow_pickle=False) as f:
        meta = json.loads(str(f["metadata"]))
        sums = {k[5:]: np.array(f[k]) for k in f.files if k.startswith("sums_")}
        hist = {k[5:]: np.array(f[k]) for k in f.files if k.startswith("hist_")} or None
    if meta.get("format") != RESULT_FORMAT:
        raise ValueError(f"{path}: not a jaxcouette DSMC result (format {meta.get('format')!r})")
    s = meta["settings"]
    return SimulationResult(
        scene=Scene.from_dict(s["scene"]), params=Params.from_dict(s["params"]),
        columns=tuple(s["columns"]), sums=sums, samples_per_block=s["samples_per_block"],
        steps=s["steps"], transient=s["transient"], wall_time=s["wall_time"],
        compile_time=s.get("compile_time", 0.0),
        key_data=None if s["key_data"] is None else np.asarray(s["key_data"], np.uint32),
        budgets=tuple(s["budgets"]), devices=s.get("devices", 1), metadata=meta, histograms=hist)


def _atomic_savez(path, **arrays):
    path = os.fspath(path)
    tmp = f"{path}.tmp-{os.getpid()}"
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


# ---------------------------------------------------------------------------------- the loop
def member_keys(key, n):
    """The member keys of an ensemble of ``n`` from one seed/key: ``jax.random.split(key, n)``
    (a single run, n = 0, uses the key itself). Running member i alone with key
    ``member_keys(key, n)[i]`` reproduces it."""
    key = as_key(key)
    return key if n == 0 else jax.random.split(key, n)


def device_params(params: Params):
    """(E, params with a leading member axis as jax arrays) of checked numpy params."""
    lead = len(params.ensemble_shape)
    E = params.ensemble_shape[0] if lead else 1
    return E, Params(*(jnp.asarray(np.reshape(v, (E,) + np.shape(v)[lead:])) for v in params))


def member_key_array(key, params):
    """(E,) typed member keys: the key itself for a single run, :func:`member_keys` for an
    ensemble, or an explicit array of E keys."""
    if not params.ensemble_shape:
        k = as_key(key)
        if k.ndim:
            raise ValueError(f"key: a single run takes one key, got an array of shape {k.shape}")
        return k[None]
    E = params.ensemble_shape[0]
    k = as_key(key)
    if k.ndim == 0:
        return member_keys(k, E)
    if k.shape != (E,):
        raise ValueError(f"key: expected one key or {E} member keys, got shape {k.shape}")
    return k


def _check_tables(scene, tables):
    try:
        c, w = tables
        t = (int(c), int(w))
    except (TypeError, ValueError):
        raise ValueError(f"tables must be (collision rows, wall rows), got {tables!r}") from None
    if min(t) < 1 or t != tuple(tables):
        raise ValueError(f"tables must be two positive integers (collision rows, wall rows), got {tables!r}")
    return t


def resolve_devices(devices, E):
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
    return devices[:max(1, E)]  # never more devices than members (the rest would only run copies)


class _Plan(NamedTuple):
    steps: int
    transient: int
    blocks: int
    block_len: int
    every: int
    chunk_steps: int


#: Sampling blocks of a run by default (the error analysis reads their autocorrelation).
DEFAULT_BLOCKS = 64


def _plan(scene, steps, transient, blocks, chunk_steps):
    scalar("steps", steps, 1, integer=True)
    scalar("transient", transient, 0, integer=True)
    if blocks is None:
        blocks = max(1, min(DEFAULT_BLOCKS, (steps - transient) // scene.sample_every))
    scalar("blocks", blocks, 1, integer=True)
    scalar("chunk_steps", chunk_steps, 1, integer=True)
    if transient >= steps:
        raise ValueError(f"transient must lie in [0, steps) = [0, {steps}), got {transient}")
    every = scene.sample_every
    block_len = ((steps - transient) // blocks // every) * every
    if block_len == 0:
        raise ValueError(
            f"steps - transient = {steps - transient} is too short for blocks={blocks} blocks of "
            f"sample_every={every} steps; need steps - transient >= {blocks * every}")
    return _Plan(steps, steps - block_len * blocks, blocks, block_len, every, chunk_steps)


def _checkpoint_interval(every):
    """``checkpoint_every`` as ("s", seconds) or ("steps", n): a number is seconds (>= 0), a string
    ``"<n> steps"`` (n >= 1) or ``"<x> s"`` names its unit."""
    if isinstance(every, str):
        parts = every.split()
        unit = parts[1] if len(parts) == 2 else None
        try:
            x = float(parts[0]) if parts else math.nan
        except ValueError:
            x = math.nan
        if unit in ("step", "steps") and x >= 1 and x == int(x):
            return "steps", int(x)
        if unit in ("s", "sec", "seconds") and x >= 0:
            return "s", x
        raise ValueError(f"checkpoint_every must be seconds (a number >= 0) or a string '<n> steps' / "
                         f"'<x> s', got {every!r}")
    return "s", float(scalar("checkpoint_every", every, 0.0))


class _Run:
    """Mutable run position (what a checkpoint holds)."""

    def __init__(self, scene, params, plan, state, acc, blocks_done, position, budgets, start_key=None):
        self.scene, self.params, self.plan = scene, params, plan
        self.state, self.acc, self.blocks_done = state, acc, blocks_done
        self.position, self.budgets = position, budgets
        self.start_key = start_key  # key data of the members' keys at step 0 (None: unknown)


def zeros_acc(scene, E):
    acc = tuple(jnp.zeros((E, scene.ncells, len(scene.sample_columns)), jnp.float64)
                for _ in scene.species)
    if scene.velocity_histograms is not None:  # then one (1, width) count vector per species
        acc = acc + tuple(jnp.zeros((E, 1, histogram_width(scene)), jnp.float64)
                          for _ in scene.species)
    return acc


def _next_chunk(plan, position):
    """(steps, n_groups, group_len, sample) of the next chunk from ``position``: transient chunks
    (one group; the first one short, so that the event tables adapt early), then sampling chunks
    of whole sampling groups that never cross a block boundary."""
    if position < plan.transient:
        n = min(plan.transient - position, plan.chunk_steps if position else min(100, plan.chunk_steps))
        return n, 1, n, False
    into = (position - plan.transient) % plan.block_len
    n = min(plan.block_len - into, max(plan.every, (plan.chunk_steps // plan.every) * plan.every))
    return n, n // plan.every, plan.every, True


def _spans_processes(devices):
    """Whether ``devices`` include devices of other processes (``jax.distributed``)."""
    return any(d.process_index != jax.process_index() for d in devices)


def _global(tree, devices):
    """Several processes: host-local arrays holding *every* member -> global arrays split over
    ``devices`` along the member axis, padded to a multiple of the devices with copies of the last
    member (each process keeps only its devices' members). Global arrays pass unchanged."""
    sharding = jax.sharding.NamedSharding(_mesh(devices), jax.sharding.PartitionSpec("ensemble"))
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


def _host(x, E):
    """numpy copy of the first ``E`` members of ``x``, gathered from every process when ``x``
    spans several (a collective: every process calls it)."""
    if isinstance(x, jax.Array) and not x.is_fully_addressable:
        from jax.experimental import multihost_utils

        if jnp.issubdtype(x.dtype, jax.dtypes.prng_key):
            return jax.random.wrap_key_data(jnp.asarray(_host(jax.random.key_data(x), E)))
        x = multihost_utils.process_allgather(x, tiled=True)
    return np.asarray(x)[:E]


def _execute(run: _Run, *, devices, progress, checkpoint, checkpoint_every, t_start):
    scene, plan = run.scene, run.plan
    E, jp = device_params(run.params)
    multi = _spans_processes(devices)
    if multi:  # jax.distributed: every process holds all members on the host, runs its devices' share
        if checkpoint is not None:
            raise ValueError("checkpoint: restart files are not written when devices span several "
                             "processes (jax.distributed); run without checkpoint=")
        jp = _global(jp, devices)
    particles = scene.species_particles
    last_report = [t_start]
    last_ckpt = time.perf_counter()
    last_ckpt_pos = run.position
    ck_unit, ck_every = _checkpoint_interval(checkpoint_every)
    ups = scene.total_particles * E

    def report(label, force=False):
        now = time.perf_counter()
        el = now - t_start
        show = progress if progress is not None else el > 10.0
        if show and (force or now - last_report[0] > 5.0):
            done = run.position
            rate = done / max(el, 1e-9)
            eta = (plan.steps - done) / max(rate, 1e-9)
            print(f"[dsmc] {label}: step {done}/{plan.steps} ({100 * done / plan.steps:.0f}%), "
                  f"{rate * ups:.3g} particle-updates/s, elapsed {el:.0f} s, ETA {eta:.0f} s",
                  file=sys.stderr, flush=True)
            last_report[0] = now

    while run.position < plan.steps:
        n, n_groups, group_len, sample = _next_chunk(plan, run.position)
        while True:
            state, acc0 = (_global(run.state, devices), _global(run.acc, devices)) if multi else (run.state, run.acc)
            st, acc, mx = chunk_program(scene, run.budgets, devices, state, acc0, jp,
                                         np.int32(n_groups), np.int32(group_len), np.bool_(sample))
            used = _host(mx, E).max(axis=0)  # (S, 2) over members
            over = bool(np.any(used.max(axis=0) > np.asarray(run.budgets)))
            new = grow_budgets(run.budgets, used, particles, caps=table_caps(scene))
            if over:
                if new == tuple(run.budgets):
                    raise ValueError(
                        f"dt: the collision events of one step need more event-table rows than the "
                        f"largest table ({table_caps(scene)[0]} rows; used {used.max(axis=0).tolist()}); "
                        f"use a smaller dt or more particles per cell")
                if progress:
                    print(f"[dsmc] event table overflow at step {run.position}: redoing the chunk "
                          f"with tables {new}", file=sys.stderr, flush=True)
                run.budgets = new
                continue
            run.budgets = new
            break
        run.state, run.acc = st, acc
        run.position += n
        label = "transient"
        if sample:
            b = (run.position - plan.transient - 1) // plan.block_len
            label = f"block {b + 1}/{plan.blocks}"
            if (run.position - plan.transient) % plan.block_len == 0:
                run.blocks_done.append(tuple(_host(a, E) for a in run.acc))
                run.acc = carry_frame(scene, zeros_acc(scene, E), run.blocks_done[-1])  # histogram frame
        report(label, force=run.position == plan.steps)
        due = (run.position - last_ckpt_pos >= ck_every if ck_unit == "steps"
               else time.perf_counter() - last_ckpt >= ck_every)
        if checkpoint is not None and run.position < plan.steps and due:
            _write_checkpoint(checkpoint, run)
            last_ckpt, last_ckpt_pos = time.perf_counter(), run.position
    jax.block_until_ready(run.state)
    if multi:  # the result holds every member in every process, as a one-process run
        run.state = jax.tree_util.tree_map(lambda x: jnp.asarray(_host(x, E)), run.state)
        run.acc = tuple(jnp.asarray(_host(a, E)) for a in run.acc)


def _finish(run: _Run, *, devices, t_start, cc, squeeze) -> SimulationResult:
    scene, plan = run.scene, run.plan
    sums = {}
    for s, name in enumerate(scene.species):
        arr = np.stack([b[s] for b in run.blocks_done], axis=1)  # (E, B, C, k)
        sums[name] = arr[0] if squeeze else arr
    hist = None
    if scene.velocity_histograms is not None:
        S = len(scene.species)
        hist = {}
        for s, name in enumerate(scene.species):
            arr = np.stack([b[S + s][:, 0] for b in run.blocks_done], axis=1)  # (E, B, width)
            hist[name] = arr[0] if squeeze else arr
    state = jax.tree_util.tree_map(lambda x: x[0], run.state) if squeeze else run.state
    keys = np.asarray(jax.random.key_data(state.key))
    res = SimulationResult(
        scene=scene, params=run.params, columns=scene.sample_columns, sums=sums,
        samples_per_block=plan.block_len // plan.every, steps=plan.steps, transient=plan.transient,
        wall_time=time.perf_counter() - t_start, compile_time=cc.seconds, state=state,
        key_data=keys, budgets=run.budgets, devices=len(devices), histograms=hist)
    res.metadata = run_metadata(**res.settings())
    return res


def simulate(scene: Scene, params: Params, *, key, steps: int, transient: int = 0, blocks: Optional[int] = None,
             state: Optional[State] = None, progress=None, chunk_steps: int = 2000, devices=None,
             checkpoint=None, checkpoint_every=300.0, tables=None) -> SimulationResult:
    """Run the DSMC of ``scene`` with ``params`` and return the per-block sampled moment sums.

    Args:
        scene: the :class:`~.scene.Scene` (static: fixes the compiled program).
        params: :class:`~.params.Params`; a leading ensemble axis (E,) runs E members at once.
        key: int seed or jax PRNG key; an ensemble uses :func:`member_keys` (or give an array of E
            keys). The same key and arguments give bit-identical results, however chunked.
        steps: total time steps (>= 1), transient included.
        transient: steps run before sampling starts (discarded). The remaining
            ``steps - transient`` form ``blocks`` equal blocks whose length is a multiple of
            ``scene.sample_every``; a remainder is added to the transient.
        blocks: sampling blocks: the time series of the error analysis (:mod:`~.errors`; it needs
            >= 32 blocks, and blocks shorter than the correlation times, to measure them). None:
            :data:`DEFAULT_BLOCKS`, or one per sampling group when the run has fewer groups.
        state: continue from this state (ensemble axis like params) instead of a fresh one.
        progress: progress lines on stderr, at most one per 5 s (True/False; None: only once the
            run has taken 10 s).
        chunk_steps: steps per call of the compiled program (progress/checkpoint granularity; it
            changes nothing in the results).
        devices: None (default device), a number of devices, ``"all"``, or a list of devices; the
            ensemble members are split across them (when their number is not a multiple of the
            devices, copies of the last member fill the last device and are dropped).
        checkpoint: path of a restart file written during the run (see :func:`resume`). If the
            file exists and is a checkpoint of this run (same scene, params, key, steps,
            transient, blocks), the run resumes from it; any other existing file (another run's
            checkpoint, a corrupt or truncated file) raises ValueError naming it and is left
            untouched.
        checkpoint_every: how often the restart file is written, at chunk boundaries: a number
            of seconds (default 300; 0: after every chunk) or a string ``"<n> steps"`` (at the
            first chunk boundary after every n steps; ``chunk_steps`` bounds the granularity).
        tables: initial event-table rows ``(collision, wall)`` (default: estimated by
            :func:`~.step.table_budgets`). A tuning knob: tables grow when used up, an overflow
            is redone, and the results do not depend on it.

    Returns:
        :class:`SimulationResult`.
    """
    if not isinstance(scene, Scene):
        raise ValueError(f"scene must be a dsmc.Scene, got {type(scene).__name__}")
    check_float64()
    params = check_params(scene, params)
    plan = _plan(scene, steps, transient, blocks, chunk_steps)
    _checkpoint_interval(checkpoint_every)
    if checkpoint is not None:
        scene.to_dict()  # a restart file needs a lossless scene: refuse a non-importable model now
    budgets = table_budgets(scene, params) if tables is None else _check_tables(scene, tables)
    squeeze = not params.ensemble_shape
    devs = resolve_devices(devices, 1 if squeeze else params.ensemble_shape[0])
    E, jp = device_params(params)
    keys = member_key_array(key, params)
    if checkpoint is not None and os.path.exists(checkpoint):
        # an existing restart file: resume it if it is this run, otherwise refuse (never overwrite)
        _check_same_run(checkpoint, scene, params, plan, keys, state)
        res = resume(checkpoint, progress=progress, devices=devices, checkpoint=checkpoint,
                     checkpoint_every=checkpoint_every)
        res.scene = scene  # equal to the file's; the caller's carries its result shapes
        return res
    t0 = time.perf_counter()
    with CompileCounter() as cc:
        if state is None:
            st = init_program(scene, jp, keys)
        else:
            st = jax.tree_util.tree_map(lambda x: x[None], state) if squeeze else state
            st = st._replace(key=keys)
        run = _Run(scene, params, plan, st, zeros_acc(scene, E), [], 0, budgets,
                   start_key=None if state is not None else np.asarray(jax.random.key_data(keys)))
        _execute(run, devices=devs, progress=progress, checkpoint=checkpoint,
                 checkpoint_every=checkpoint_every, t_start=t0)
    res = _finish(run, devices=devs, t_start=t0, cc=cc, squeeze=squeeze)
    if checkpoint is not None and os.path.exists(checkpoint):
        os.remove(checkpoint)  # the run is complete: the result supersedes the restart file
    return res


# -------------------------------------------------------------------------------- checkpoints
def _write_checkpoint(path, run: _Run):
    scene, plan = run.scene, run.plan
    arrays = {f"params_{k}": np.asarray(v) for k, v in run.params._asdict().items()}
    arrays["key_data"] = np.asarray(jax.random.key_data(run.state.key))
    if run.start_key is not None:
        arrays["start_key_data"] = np.asarray(run.start_key)
    arrays["step"] = np.asarray(run.state.step)
    for s, sp in enumerate(run.state.species):
        for f in SpeciesState._fields:
            arrays[f"s{s}_{f}"] = np.asarray(getattr(sp, f))
        arrays[f"acc{s}"] = np.asarray(run.acc[s])
        if run.blocks_done:
            arrays[f"blocks{s}"] = np.stack([b[s] for b in run.blocks_done])
    for j in range(len(run.state.species), len(run.acc)):  # histogram counts (opt-in)
        arrays[f"acc{j}"] = np.asarray(run.acc[j])
        if run.blocks_done:
            arrays[f"blocks{j}"] = np.stack([b[j] for b in run.blocks_done])
    info = dict(format=CHECKPOINT_FORMAT, scene=scene.to_dict(), plan=plan._asdict(),
                position=run.position, blocks_done=len(run.blocks_done),
                budgets=list(run.budgets), ensemble=bool(run.params.ensemble_shape))
    meta = run_metadata(**info)
    _atomic_savez(path, checkpoint=np.array(json.dumps(meta)), **arrays)


class Checkpoint(NamedTuple):
    """A restart file's content (see :func:`load_checkpoint`)."""

    scene: Scene
    params: Params
    position: int
    steps: int
    metadata: dict


def _read_checkpoint(path):
    """(metadata, settings, arrays) of a restart file; ValueError naming the file for anything
    that is not a complete checkpoint (the file is only read, never changed)."""
    try:
        with np.load(path, allow_pickle=False) as f:
            meta = json.loads(str(f["checkpoint"]))
            arrays = {k: np.array(f[k]) for k in f.files if k != "checkpoint"}
        info = meta["settings"]
    except Exception as e:  # truncated zip, not an npz, missing entries, bad JSON
        raise ValueError(f"{os.fspath(path)}: not a readable jaxcouette DSMC checkpoint "
                         f"({type(e).__name__}: {e}); the file was left untouched") from None
    if not isinstance(info, dict) or info.get("format") != CHECKPOINT_FORMAT:
        fmt = info.get("format") if isinstance(info, dict) else None
        raise ValueError(f"{os.fspath(path)}: not a jaxcouette DSMC checkpoint (format {fmt!r}); "
                         "the file was left untouched")
    return meta, info, arrays


def _check_same_run(path, scene, params, plan, keys, state):
    """Raise ValueError (naming the file and what differs) unless ``path`` is a checkpoint of the
    run that ``simulate`` was asked to do."""
    where = os.fspath(path)
    _, info, arrays = _read_checkpoint(path)
    diff = []
    try:
        if Scene.from_dict(info["scene"]) != scene:
            diff.append("scene")
        for k in Params._fields:
            a, b = arrays[f"params_{k}"], np.asarray(getattr(params, k))
            if a.shape != b.shape or not np.array_equal(a, b):
                diff.append(f"params.{k}")
        if _Plan(**info["plan"])._replace(chunk_steps=0) != plan._replace(chunk_steps=0):
            diff.append("steps/transient/blocks")
        if state is not None:
            diff.append("state (a run continued from a state cannot be matched to a checkpoint)")
        elif "start_key_data" not in arrays or not np.array_equal(arrays["start_key_data"],
                                                                   np.asarray(jax.random.key_data(keys))):
            diff.append("key")
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"{where}: not a complete jaxcouette DSMC checkpoint ({type(e).__name__}: {e}); "
                         "the file was left untouched") from None
    if diff:
        raise ValueError(f"{where} is a checkpoint of another run ({', '.join(diff)} differ); it was left "
                         "untouched: pass another checkpoint path, or remove the file to start afresh")


def load_checkpoint(path) -> Checkpoint:
    """Scene, params, position and metadata of a restart file (without resuming)."""
    meta, info, arrays = _read_checkpoint(path)
    params = Params(**{k: arrays[f"params_{k}"] for k in Params._fields})
    return Checkpoint(Scene.from_dict(info["scene"]), params, info["position"], info["plan"]["steps"], meta)


def resume(path, *, progress=None, devices=None, checkpoint=True, checkpoint_every=300.0
           ) -> SimulationResult:
    """Continue a run from its restart file; the result equals the uninterrupted run bit for bit.

    Args:
        path: the checkpoint written by :func:`simulate` (or an earlier :func:`resume`).
        checkpoint: keep writing checkpoints to ``path`` (True), to another path, or not (None/False).
        progress, devices, checkpoint_every: as in :func:`simulate`.
    """
    meta, info, arrays = _read_checkpoint(path)
    scene = Scene.from_dict(info["scene"])
    params = check_params(scene, Params(**{k: arrays[f"params_{k}"] for k in Params._fields}))
    plan = _Plan(**info["plan"])
    squeeze = not info["ensemble"]
    E = 1 if squeeze else params.ensemble_shape[0]
    devs = resolve_devices(devices, E)
    species = tuple(SpeciesState(*(jnp.asarray(arrays[f"s{s}_{f}"]) for f in SpeciesState._fields))
                    for s in range(len(scene.species)))
    state = State(key=jax.random.wrap_key_data(jnp.asarray(arrays["key_data"], jnp.uint32)),
                  step=jnp.asarray(arrays["step"]), species=species)
    n_acc = len(scene.species) * (1 if scene.velocity_histograms is None else 2)
    acc = tuple(jnp.asarray(arrays[f"acc{s}"]) for s in range(n_acc))
    nb = info["blocks_done"]
    blocks_done = [tuple(arrays[f"blocks{s}"][b] for s in range(n_acc)) for b in range(nb)]
    run = _Run(scene, params, plan, state, acc, blocks_done, info["position"], tuple(info["budgets"]),
               start_key=arrays.get("start_key_data"))
    ck = os.fspath(path) if checkpoint is True else (checkpoint or None)
    t0 = time.perf_counter()
    with CompileCounter() as cc:
        _execute(run, devices=devs, progress=progress, checkpoint=ck,
                 checkpoint_every=checkpoint_every, t_start=t0)
    res = _finish(run, devices=devs, t_start=t0, cc=cc, squeeze=squeeze)
    res.metadata["resumed_from"] = dict(path=os.fspath(path), position=info["position"],
                                        written=meta.get("time"))
    if ck is not None and os.path.exists(ck):
        os.remove(ck)
    return res


# --------------------------------------------------------------------------------- throughput
class Throughput(NamedTuple):
    """Measured speed of the time loop (compilation excluded): particle-updates per second of all
    species and members, seconds per step, compile seconds, particles per member, ensemble size,
    devices, and the CPU seconds per step of this process (all its threads; on a shared machine
    less sensitive to the other load than the wall time). With ``repeats`` > 1: medians."""

    updates_per_s: float
    seconds_per_step: float
    compile_seconds: float
    particles: int
    ensemble: int
    devices: int
    cpu_seconds_per_step: float = float("nan")


def throughput(scene: Scene, params: Params, *, steps: int = 200, key=0, devices=None,
               warmup: int = 50, repeats: int = 1) -> Throughput:
    """Speed of the compiled time loop as :func:`simulate` runs it (groups of
    ``scene.sample_every`` steps, the last one sampling), after ``warmup`` steps that compile the
    program and size the event tables; ``repeats`` timed calls of ``steps`` steps, medians."""
    check_float64()
    params = check_params(scene, params)
    scalar("steps", steps, 1, integer=True)
    scalar("warmup", warmup, 1, integer=True)
    scalar("repeats", repeats, 1, integer=True)
    devs = resolve_devices(devices, params.ensemble_shape[0] if params.ensemble_shape else 1)
    E, jp = device_params(params)
    keys = member_key_array(key, params)
    every = scene.sample_every
    call = lambda st, acc, b, n: chunk_program(scene, b, devs, st, acc, jp,  # noqa: E731
                                                np.int32(n // every), np.int32(every), np.bool_(True))
    with CompileCounter() as cc:
        st = init_program(scene, jp, keys)
        acc = zeros_acc(scene, E)
        budgets = table_budgets(scene, params)
        for _ in range(4):  # until the tables stop growing (the timed call must not compile)
            st, acc, mx = call(st, acc, budgets, max(every, warmup // every * every))
            new = grow_budgets(budgets, np.asarray(mx).max(axis=0), scene.species_particles,
                               caps=table_caps(scene))
            if new == budgets:
                break
            budgets = new
        jax.block_until_ready(st)
    n = max(every, steps // every * every)
    wall, cpu = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        st, acc, _ = call(st, acc, budgets, n)
        jax.block_until_ready(st)
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    dt, dc = float(np.median(wall)), float(np.median(cpu))
    return Throughput(scene.total_particles * E * n / dt, dt / n, cc.seconds,
                      scene.total_particles, E, len(devs), dc / n)
