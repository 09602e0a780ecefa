r"""The DSMC time loop — the one driver of every scene (Couette, uniform shear flow, homogeneous
cooling): :func:`simulate` and :func:`resume`.

:func:`simulate` runs a :class:`~.scene.Scene` with :class:`~.params.Params` — one run, or an
**ensemble** when the params carry a leading axis (members = different wall speeds, lengths, time
steps, seeds of one scene, vmapped in one program; spread over ``devices``, :mod:`.devices`).
The whole run is **one compiled program** per (scene, ensemble size, table sizes, devices):
transient and sampling chunks, any chunk length, any physical values reuse it.

Schedule: ``transient`` steps, then ``blocks`` sampling blocks of ``block_len`` steps (a multiple of
``scene.sample_every``; every ``sample_every``-th step of a block samples: it adds the
:func:`~.step.accumulators` of the step — cell sums, opt-in histogram counts, HCS observables — to
the block's sums). The host loop calls the program on chunks of at most ``chunk_steps`` steps; the
block accumulators travel *inside* the program, so neither the chunking nor a checkpoint/resume
changes a single bit of the result (random numbers depend only on (key, step, species, event,
row): see :mod:`jaxcouette.dsmc.step`). Event tables: :func:`run_chunk`, the one place where they
grow — a chunk whose tables overflowed (more events than rows, seen in the returned counts) is
redone from its start with larger tables and gives exactly the numbers an unbounded table would.

Restart files: :mod:`.checkpoint` (``checkpoint=PATH``, ``checkpoint_every_steps=``,
``checkpoint_every_seconds=``); results: :mod:`.results`.
"""
from __future__ import annotations

import dataclasses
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
from . import checkpoint as _ckpt
from .compiles import CompileCounter
from .devices import device_params, mesh, resolve_devices, spans_processes, to_global, to_host
from .histograms import histogram_counts
from .params import Params, check_params
from .results import SimulationResult
from .scene import Scene
from .step import State, accumulators, advance, as_key, draw_tables, grow_budgets, init_state, table_budgets, table_caps

__all__ = ["simulate", "resume", "member_keys", "member_key_array", "run_chunk", "chunk_program", "init_program",
           "initial_states", "zeros_acc", "Plan", "make_plan", "DEFAULT_BLOCKS"]


# --------------------------------------------------------------------------- compiled program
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
    S = len(scene.species)

    def draw(st):
        return draw_tables(scene, budgets, st.key, st.step)

    def step(st, tables, smp):
        st, sums, cnt = advance(scene, params, st, tables, smp)
        return st, draw(st), sums, cnt

    def plain(i, carry):
        st, tables, mx = carry
        st, tables, _, cnt = step(st, tables, False)
        return st, tables, jnp.maximum(mx, cnt)

    n_cell = len(accumulators(scene)) - int(scene.hcs)

    def group(g, carry):
        st, tables, acc, mx = carry
        st, tables, mx = jax.lax.fori_loop(0, group_len - 1, plain, (st, tables, mx))
        pre = st
        st, tables, sums, cnt = step(st, tables, True)
        if scene.velocity_histograms is not None:  # opt-in: off, the program is unchanged
            sums = tuple(sums[:S]) + histogram_counts(scene, params, pre) + tuple(sums[S:])
        # the HCS observables are added inside the select, where XLA fuses the addition with
        # their last product (one rounding) as the HCS program before the one driver did: the same bits
        acc = tuple(a + jnp.where(sample, s, 0.0) if j < n_cell else jnp.where(sample, a + s, a)
                    for j, (a, s) in enumerate(zip(acc, sums)))
        return st, tables, acc, jnp.maximum(mx, cnt)

    mx0 = jnp.zeros((S, 2), jnp.int32)
    st, _, acc, mx = jax.lax.fori_loop(0, n_groups, group, (state, draw(state), acc, mx0))
    return st, acc, mx


@partial(jax.jit, static_argnums=(0, 1, 2))
def chunk_program(scene, budgets, devices, state, acc, params, n_groups, group_len, sample):
    """The compiled chunk: every member (vmapped; over several ``devices`` with ``shard_map``) runs
    ``n_groups`` groups of ``group_len`` steps. Returns (state, acc, max event counts (E, S, 2))."""
    body = jax.vmap(partial(_member_chunk, scene, budgets), in_axes=(0, 0, 0, None, None, None))
    if len(devices) == 1:
        return body(state, acc, params, n_groups, group_len, sample)
    P = jax.sharding.PartitionSpec
    e, r = P("ensemble"), P()
    # members never communicate: no collectives, so the varying-axis checks are not needed
    sharded = jax.shard_map(body, mesh=mesh(devices), in_specs=(e, e, e, r, r, r), out_specs=e,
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
    """The initial states of the members (member axis first)."""
    return jax.vmap(partial(init_state, scene))(params, keys)


def initial_states(scene, params, jp, keys):
    """The initial states of the members (member axis first): :func:`init_program`, except for an
    HCS scene, whose states are built op by op, member by member (as ``run_hcs`` built them before
    it ran on this loop: a compiled build rounds the mean-velocity subtraction differently, and
    HCS runs keep their bits)."""
    if not scene.hcs:
        return init_program(scene, jp, keys)
    members = [init_state(scene, params.member(i) if params.ensemble_shape else params, keys[i])
               for i in range(keys.shape[0])]
    st = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *[m._replace(key=None) for m in members])
    return st._replace(key=keys)


def zeros_acc(scene, E):
    """Empty block accumulators of ``E`` members: one float64 array (E, rows, cols) per
    :func:`~.step.accumulators` entry."""
    return tuple(jnp.zeros((E,) + shape, jnp.float64) for _, shape in accumulators(scene))


def run_chunk(scene, devices, state, acc, params, budgets, n_groups, group_len, sample, *, E, progress=False,
              position=None):
    """One call of :func:`chunk_program` with event tables that suffice — the one place where the
    tables grow: a call whose tables overflowed (more events than rows in some step) is redone
    from the chunk start with grown tables (:func:`~.step.grow_budgets`), so the result is that of
    unbounded tables. Returns ``(state, acc, budgets)``: the budgets grown where the largest use
    came within 10 % of the size (for the next chunk). ValueError when a step needs more rows
    than the largest table (``dt`` too large)."""
    budgets = tuple(budgets)
    caps = table_caps(scene)
    while True:
        st, a, mx = chunk_program(scene, budgets, devices, state, acc, params, np.int32(n_groups),
                                  np.int32(group_len), np.bool_(sample))
        used = to_host(mx, E).max(axis=0)  # (S, 2) over members
        new = grow_budgets(budgets, used, scene.species_particles, caps=caps)
        if not np.any(used.max(axis=0) > np.asarray(budgets)):
            return st, a, new
        if new == budgets:
            raise ValueError(
                f"dt: the collision events of one step need more event-table rows than the "
                f"largest table ({caps[0]} rows; used {used.max(axis=0).tolist()}); "
                f"use a smaller dt or more particles per cell")
        if progress:
            print(f"[dsmc] event table overflow at step {position}: redoing the chunk "
                  f"with tables {new}", file=sys.stderr, flush=True)
        budgets = new


# ---------------------------------------------------------------------------------- schedule
class Plan(NamedTuple):
    """The schedule of a run: ``steps`` in all, ``transient`` discarded, ``blocks`` sampling blocks of
    ``block_len`` steps (sampling every ``every``-th step), host chunks of <= ``chunk_steps``."""

    steps: int
    transient: int
    blocks: int
    block_len: int
    every: int
    chunk_steps: int


#: Sampling blocks of a run by default (the error analysis reads their autocorrelation).
DEFAULT_BLOCKS = 64


def make_plan(scene, steps, transient, blocks, chunk_steps) -> Plan:
    """The :class:`Plan` of ``steps`` with ``transient`` and ``blocks`` (a remainder of the blocks is
    added to the transient); ValueError naming the argument that does not fit."""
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
    return Plan(steps, steps - block_len * blocks, blocks, block_len, every, chunk_steps)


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


# ---------------------------------------------------------------------------------- the loop
def member_keys(key, n):
    """The member keys of an ensemble of ``n`` from one seed/key: ``jax.random.split(key, n)``
    (a single run, n = 0, uses the key itself). Running member i alone with key
    ``member_keys(key, n)[i]`` reproduces it."""
    key = as_key(key)
    return key if n == 0 else jax.random.split(key, n)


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


def _execute(run: _ckpt.Progress, *, devices, progress, checkpoint, interval, t_start):
    scene, plan = run.scene, run.plan
    E, jp = device_params(run.params)
    multi = spans_processes(devices)
    if multi:  # jax.distributed: every process holds all members on the host, runs its devices' share
        if checkpoint is not None:
            raise ValueError("checkpoint: restart files are not written when devices span several "
                             "processes (jax.distributed); run without checkpoint=")
        jp = to_global(jp, devices)
    last_report = [t_start]
    last_ckpt = time.perf_counter()
    last_ckpt_pos = run.position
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
        state, acc0 = (to_global(run.state, devices), to_global(run.acc, devices)) if multi else (run.state, run.acc)
        run.state, run.acc, run.budgets = run_chunk(scene, devices, state, acc0, jp, run.budgets, n_groups,
                                                    group_len, sample, E=E, progress=progress, position=run.position)
        run.position += n
        label = "transient"
        if sample:
            b = (run.position - plan.transient - 1) // plan.block_len
            label = f"block {b + 1}/{plan.blocks}"
            if (run.position - plan.transient) % plan.block_len == 0:
                run.blocks_done.append(tuple(to_host(a, E) for a in run.acc))
                run.acc = zeros_acc(scene, E)
        report(label, force=run.position == plan.steps)
        if (checkpoint is not None and run.position < plan.steps
                and interval.due(run.position - last_ckpt_pos, time.perf_counter() - last_ckpt)):
            _ckpt.write_checkpoint(checkpoint, run)
            last_ckpt, last_ckpt_pos = time.perf_counter(), run.position
    jax.block_until_ready(run.state)
    if multi:  # the result holds every member in every process, as a one-process run
        run.state = jax.tree_util.tree_map(lambda x: jnp.asarray(to_host(x, E)), run.state)
        run.acc = tuple(jnp.asarray(to_host(a, E)) for a in run.acc)


def _finish(run: _ckpt.Progress, *, devices, t_start, cc, squeeze, extra_metadata=None) -> SimulationResult:
    scene, plan = run.scene, run.plan
    blocks = {}
    for j, (name, _) in enumerate(accumulators(scene)):
        arr = np.stack([b[j] for b in run.blocks_done], axis=1)  # (E, B, rows, cols)
        if name not in scene.species:
            arr = arr[:, :, 0]  # one-row accumulators: (E, B, width)
        blocks[name] = arr[0] if squeeze else arr
    hist = None
    if scene.velocity_histograms is not None:
        hist = {name: blocks[f"hist_{name}"] for name in scene.species}
    state = jax.tree_util.tree_map(lambda x: x[0], run.state) if squeeze else run.state
    keys = np.asarray(jax.random.key_data(state.key))
    res = SimulationResult(
        scene=scene, params=run.params, columns=scene.sample_columns, sums={k: blocks[k] for k in scene.species},
        samples_per_block=plan.block_len // plan.every, steps=plan.steps, transient=plan.transient,
        wall_time=time.perf_counter() - t_start, compile_time=cc.seconds, state=state,
        key_data=keys, budgets=run.budgets, devices=len(devices), histograms=hist, hcs=blocks.get("hcs"))
    return dataclasses.replace(res, metadata=dict(run_metadata(**res.settings()), **(extra_metadata or {})))


def simulate(scene: Scene, params: Params, *, key, steps: int, transient: int = 0, blocks: Optional[int] = None,
             state: Optional[State] = None, progress=None, chunk_steps: int = 2000, devices=None,
             checkpoint=None, checkpoint_every_steps=None, checkpoint_every_seconds=None, tables=None,
             checkpoint_every=None) -> SimulationResult:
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
        checkpoint_every_steps: write the restart file at the first chunk boundary after every
            this many steps (``chunk_steps`` bounds the granularity).
        checkpoint_every_seconds: write it after this many seconds of wall time (0: after every chunk).
            With both, whichever comes first; with neither, every 300 s.
        checkpoint_every: older form, only a string naming its unit (``"500 steps"``, ``"300 s"``;
            FutureWarning); a plain number is refused (it meant seconds: give the unit).
        tables: initial event-table rows ``(collision, wall)`` (default: estimated by
            :func:`~.step.table_budgets`). A tuning knob: tables grow when used up, an overflow
            is redone, and the results do not depend on it.

    Returns:
        :class:`~.results.SimulationResult`.
    """
    if not isinstance(scene, Scene):
        raise ValueError(f"scene must be a dsmc.Scene, got {type(scene).__name__}")
    check_float64()
    params = check_params(scene, params)
    plan = make_plan(scene, steps, transient, blocks, chunk_steps)
    interval = _ckpt.checkpoint_interval(steps=checkpoint_every_steps, seconds=checkpoint_every_seconds,
                                         legacy=checkpoint_every)
    if checkpoint is not None:
        scene.to_dict()  # a restart file needs a lossless scene: refuse a non-importable model now
    budgets = table_budgets(scene, params) if tables is None else _check_tables(scene, tables)
    squeeze = not params.ensemble_shape
    devs = resolve_devices(devices, 1 if squeeze else params.ensemble_shape[0])
    E, jp = device_params(params)
    keys = member_key_array(key, params)
    if checkpoint is not None and os.path.exists(checkpoint):
        # an existing restart file: resume it if it is this run, otherwise refuse (never overwrite)
        _ckpt.check_same_run(checkpoint, scene, params, plan, keys, state)
        res = _resume(checkpoint, progress=progress, devices=devices, checkpoint=checkpoint, interval=interval)
        return dataclasses.replace(res, scene=scene)  # equal to the file's; the caller's carries its result shapes
    t0 = time.perf_counter()
    with CompileCounter() as cc:
        if state is None:
            st = initial_states(scene, params, jp, keys)
        else:
            st = jax.tree_util.tree_map(lambda x: x[None], state) if squeeze else state
            st = st._replace(key=keys)
        run = _ckpt.Progress(scene, params, plan, st, zeros_acc(scene, E), [], 0, budgets,
                             start_key=None if state is not None else np.asarray(jax.random.key_data(keys)))
        _execute(run, devices=devs, progress=progress, checkpoint=checkpoint, interval=interval, t_start=t0)
    res = _finish(run, devices=devs, t_start=t0, cc=cc, squeeze=squeeze)
    if checkpoint is not None and os.path.exists(checkpoint):
        os.remove(checkpoint)  # the run is complete: the result supersedes the restart file
    return res


def _resume(path, *, progress, devices, checkpoint, interval) -> SimulationResult:
    meta, info, run = _ckpt.restore(path)
    run.params = check_params(run.scene, run.params)
    run.plan = Plan(**run.plan)
    squeeze = not info["ensemble"]
    devs = resolve_devices(devices, 1 if squeeze else run.params.ensemble_shape[0])
    ck = os.fspath(path) if checkpoint is True else (checkpoint or None)
    t0 = time.perf_counter()
    with CompileCounter() as cc:
        _execute(run, devices=devs, progress=progress, checkpoint=ck, interval=interval, t_start=t0)
    resumed = dict(path=os.fspath(path), position=info["position"], written=meta.get("time"))
    res = _finish(run, devices=devs, t_start=t0, cc=cc, squeeze=squeeze, extra_metadata=dict(resumed_from=resumed))
    if ck is not None and os.path.exists(ck):
        os.remove(ck)
    return res


def resume(path, *, progress=None, devices=None, checkpoint=True, checkpoint_every_steps=None,
           checkpoint_every_seconds=None, checkpoint_every=None) -> SimulationResult:
    """Continue a run from its restart file; the result equals the uninterrupted run bit for bit.

    Args:
        path: the checkpoint written by :func:`simulate` (or an earlier :func:`resume`).
        checkpoint: keep writing checkpoints to ``path`` (True), to another path, or not (None/False).
        progress, devices, checkpoint_every_steps, checkpoint_every_seconds: as in :func:`simulate`.
    """
    interval = _ckpt.checkpoint_interval(steps=checkpoint_every_steps, seconds=checkpoint_every_seconds,
                                         legacy=checkpoint_every)
    return _resume(path, progress=progress, devices=devices, checkpoint=checkpoint, interval=interval)

