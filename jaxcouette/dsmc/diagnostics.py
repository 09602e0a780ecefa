"""Speed of the DSMC time loop: :func:`throughput` (the harness of ``benchmarks/dsmc_throughput.py``
and of the README's numbers). Compilations are counted by :class:`~.compiles.CompileCounter`."""
from __future__ import annotations

import time
from typing import NamedTuple

import jax
import numpy as np

from .._config import check_float64
from .._validate import scalar
from .compiles import CompileCounter
from .devices import device_params, resolve_devices
from .params import Params, check_params
from .run import initial_states, member_key_array, run_chunk, zeros_acc
from .scene import Scene
from .step import table_budgets

__all__ = ["Throughput", "throughput"]


class Throughput(NamedTuple):
    """Measured speed of the time loop (compilation excluded): particle-updates per second of all
    species and members, seconds per step, compile seconds, particles per member, ensemble size,
    devices, and the CPU seconds per step of this process (all its threads; on a shared machine
    less sensitive to the other load than the wall time); the event-table sizes it ran with. With
    ``repeats`` > 1: medians."""

    updates_per_s: float
    seconds_per_step: float
    compile_seconds: float
    particles: int
    ensemble: int
    devices: int
    cpu_seconds_per_step: float = float("nan")
    tables: tuple = ()


def throughput(scene: Scene, params: Params, *, steps: int = 200, key=0, devices=None,
               warmup: int = 50, repeats: int = 1) -> Throughput:
    """Speed of the compiled time loop as :func:`~.run.simulate` runs it (groups of
    ``scene.sample_every`` steps, the last one sampling), after ``warmup`` steps that compile the
    program and size the event tables (:func:`~.run.run_chunk`, repeated until the tables stop
    growing, so the timed calls compile nothing); ``repeats`` timed calls of ``steps`` steps,
    medians."""
    check_float64()
    params = check_params(scene, params)
    scalar("steps", steps, 1, integer=True)
    scalar("warmup", warmup, 1, integer=True)
    scalar("repeats", repeats, 1, integer=True)
    devs = resolve_devices(devices, params.ensemble_shape[0] if params.ensemble_shape else 1)
    E, jp = device_params(params)
    keys = member_key_array(key, params)
    every = scene.sample_every

    def call(st, acc, budgets, n):
        return run_chunk(scene, devs, st, acc, jp, budgets, n // every, every, True, E=E)

    with CompileCounter() as cc:
        st = initial_states(scene, params, jp, keys)
        acc = zeros_acc(scene, E)
        budgets = table_budgets(scene, params)
        for _ in range(4):  # until the tables stop growing (the timed call must not compile)
            st, acc, new = call(st, acc, budgets, max(every, warmup // every * every))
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
                      scene.total_particles, E, len(devs), dc / n, tuple(budgets))
