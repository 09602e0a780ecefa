r"""DSMC of the BGK-type kinetic model with drag (THEORY.md §9): the simulation that checks the theory.

Public API:

* :class:`Scene` (+ :class:`Walls`, :class:`LeesEdwards`, :class:`Gas`, :class:`Impurity`,
  :func:`couette_scene`, :func:`usf_scene`): a static description of the physics of a run;
* :func:`simulate` (``scene, *, key, steps, transient, blocks``) -> :class:`SimulationResult`
  (per-block raw moment sums; ``.save(path)`` / :func:`load_result`);
* :func:`measure` (result) -> bulk a, γ, η*, N, M, P_yy/p, κ*, φ*, χ, η1*, N1, M1, ... with
  jackknife errors; :func:`profiles` for the cell profiles;
* :func:`run_couette`, :func:`run_usf`: convenience entry points.

Simulation units: m2 = 1, mean gas density 1, ν2 = n2 T2^{1/2} (c = 1), so the gas mean free path at
density 1 is λ = (2T/m2)^{1/2}/ν2 = √2 at any temperature. Requires ``jax_enable_x64`` (runs in
float64) unless :func:`jaxcouette.allow_float32` was called.
"""
from __future__ import annotations

import math

from .scene import (MEAN_FREE_PATH, SAMPLE_CHOICES, Gas, Impurity, LeesEdwards, Scene, Walls,
                    couette_scene, usf_scene)
from .._validate import scalar
from .simulate import SimulationResult, SpeciesState, State, init_state, load_result, simulate
from .measure import measure, profiles, cell_moments, jackknife

__all__ = [
    "MEAN_FREE_PATH", "SAMPLE_CHOICES", "Gas", "Impurity", "LeesEdwards", "Scene", "Walls",
    "couette_scene", "usf_scene", "SimulationResult", "SpeciesState", "State", "init_state",
    "load_result", "simulate", "measure", "profiles", "cell_moments", "jackknife",
    "run_couette", "run_usf",
]

_RESULT_KEYS = ("a", "gamma", "eta", "N", "M", "Pyy", "kappa", "phi")
_IMP_KEYS = ("chi", "eta1", "N1", "M1", "Pyy1", "kappa1", "phi1")


def run_couette(*, alpha, wall_speed, wall_temperature=1.0, length=8.0 / math.sqrt(2.0),
                particles=40_000, steps=40_000, key=0, mass_ratio=None, size_ratio=1.0,
                alpha12=None, model="gk", transient=None, dt=0.01, cells=100, blocks=10,
                sample_every=5, bulk_fraction=0.5, progress=None, return_result=False):
    r"""Couette DSMC run + bulk measurement in one call.

    Geometry: diffuse plates at y = ±L/2 moving at ±wall_speed/2, both at ``wall_temperature``.

    Units:
        * ``wall_speed``: the *relative* speed U_w of the two walls, in the same velocity unit as
          ``wall_temperature`` (k_B = m2 = 1): only U_w/T_w^{1/2} matters for the reduced outputs.
        * ``length``: plate separation in **mean free paths λ_w of the wall-temperature gas at the
          mean density**, λ_w = (2T_w/m2)^{1/2}/ν2(n = 1, T_w) = √2 in simulation units (for any T_w).
          The simulation length is L_sim = length · √2; THEORY.md's run B2 (L = 8 in simulation
          units) is ``length = 8/√2 ≈ 5.657`` (the default).
        * ``dt``: time step in units of the wall-gas collision time 1/ν2(n = 1, T_w) = T_w^{-1/2}.

    Args:
        alpha: gas restitution coefficient in (0, 1].
        particles: gas particles (and impurity particles when ``mass_ratio`` is given).
        steps: total steps; ``transient`` (default 3/8 of them) are discarded.
        key: int seed or jax PRNG key.
        mass_ratio, size_ratio, alpha12: impurity μ = m1/m2, ω = d1/d2, α12 (None: α12 = α);
            no impurity is simulated when ``mass_ratio`` is None.
        model: collision-frequency preset ("gk" or "viscosity").
        cells, blocks, sample_every, bulk_fraction: numerics (THEORY.md §9.4) and the bulk window.
        progress: progress lines (None: only on long runs).
        return_result: also return the :class:`SimulationResult` (as ``(values, result)``).

    Returns:
        dict with ``a, gamma, eta, N, M, Pyy, kappa, phi`` and, with an impurity,
        ``chi, eta1, N1, M1, Pyy1, kappa1, phi1``; every value has its jackknife standard error
        under ``<name>_err``; plus diagnostics (p_spread, ...) and the run parameters
        (``L_sim``, ``dt_sim``, ``wall_time``, ``updates_per_s``).

    Limits: a bulk exists only when the channel is several mean free paths wide
    (length ≳ 5); for a < a_th (γ < 0) the theory is a principal-value continuation (§6).
    """
    scalar("alpha", alpha, 0.0, 1.0, lo_open=True)
    scalar("wall_speed", wall_speed)
    scalar("wall_temperature", wall_temperature, 0.0, lo_open=True)
    scalar("length", length, 0.0, lo_open=True)
    scalar("particles", particles, 2, integer=True)
    scalar("steps", steps, 1, integer=True)
    scalar("dt", dt, 0.0, lo_open=True)
    if transient is None:
        transient = (3 * steps) // 8
    L_sim = float(length) * MEAN_FREE_PATH
    dt_sim = float(dt) / math.sqrt(float(wall_temperature))
    sc = couette_scene(alpha=alpha, wall_speed=wall_speed, length=L_sim, particles=particles,
                       wall_temperature=wall_temperature, mass_ratio=mass_ratio,
                       size_ratio=size_ratio, alpha12=alpha12, model=model, cells=cells, dt=dt_sim,
                       sample_every=sample_every)
    res = simulate(sc, key=key, steps=steps, transient=transient, blocks=blocks, progress=progress)
    out = measure(res, bulk_fraction=bulk_fraction)
    out.update({"L_sim": L_sim, "dt_sim": dt_sim, "wall_time": res.wall_time,
                "updates_per_s": res.particle_updates / res.wall_time})
    return (out, res) if return_result else out


def run_usf(*, alpha, shear_rate=None, particles=20_000, steps=4000, key=0, model="gk",
            transient=None, dt=0.02, blocks=10, sample_every=2, mass_ratio=None, size_ratio=1.0,
            alpha12=None, progress=None, return_result=False):
    r"""Homogeneous Lees–Edwards uniform shear flow (THEORY.md §9.6) + measurement.

    The box starts at T = 1 (ν = 1 at unit density); the temperature then evolves until the reduced
    shear rate a = shear_rate/ν(T) is steady, a -> a_th = [(3/2) z (1+z)²]^{1/2}. ``shear_rate``
    defaults to a_th itself (steady from the start); ``dt`` is in units of 1/ν at T = 1.

    Returns:
        dict a, eta, N, M, Pyy (and impurity chi, eta1, N1, M1, Pyy1) with ``_err`` keys.
    """
    from ..models import get_model

    scalar("alpha", alpha, 0.0, 1.0, lo_open=True)
    z = float(get_model(model).z(float(alpha)))
    if shear_rate is None:
        shear_rate = math.sqrt(1.5 * z * (1 + z) ** 2)
    if transient is None:
        transient = steps // 4
    sc = usf_scene(alpha=alpha, shear_rate=shear_rate, particles=particles, model=model, dt=dt,
                   sample_every=sample_every, mass_ratio=mass_ratio, size_ratio=size_ratio,
                   alpha12=alpha12)
    res = simulate(sc, key=key, steps=steps, transient=transient, blocks=blocks, progress=progress)
    out = measure(res)
    out.update({"wall_time": res.wall_time, "updates_per_s": res.particle_updates / res.wall_time})
    return (out, res) if return_result else out
