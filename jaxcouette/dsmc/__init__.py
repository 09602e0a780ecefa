r"""DSMC of the BGK-type kinetic model with drag (docs/theory.md §9), and of inelastic hard spheres
(``collisions="hard_spheres"``: the Boltzmann and Boltzmann–Lorentz equations the model stands for).

The input deck declares the physics, the values are data:

* :class:`Scene` (static, hashable: boundary, particles, impurity species, collision operator,
  model, drag, cells, sampled moments, precision) and :class:`Params` (a pytree: α, α12, μ, ω, U_w,
  T_w, L, Δt, ...; a leading axis = an **ensemble** run side by side); :func:`couette` and
  :func:`usf` build both;
* :func:`simulate` (``scene, params, *, key, steps, transient, blocks, devices, checkpoint``) ->
  :class:`SimulationResult`; :func:`resume` continues from a restart file (bit-identical);
* :func:`measure` -> :class:`Measurement` (the theory's field names with ``_err``, ``_neff``,
  ``_ens_err`` and covariances from the correlation-aware analysis of :mod:`.errors`); :func:`profiles`; :func:`compare_with_theory` (theory at the measured a, with the error of the
  difference);
* :func:`run_couette`, :func:`run_usf`: one call from physical settings to a measurement (the
  keywords of :func:`couette` / :func:`usf` plus the run settings);
* :class:`System` (:mod:`jaxcouette.system`): the physical system (α, model, tracers) as one value;
  ``system=`` in place of the separate keywords, ``Measurement.system`` back;
* :func:`run_hcs`: the homogeneous cooling state (ζ*, a2, χ with error bars) on the same driver
  (:func:`homogeneous_cooling` -> :func:`simulate` -> :func:`measure_hcs`: ensembles, devices,
  restart files, histograms); :func:`sonine_zeta_star`, :func:`sonine_a2` (first-Sonine values);
* :func:`single_step` (one step, for inspection), :func:`throughput`, :class:`CompileCounter`.

Modules: ``scene``, ``params`` (what is simulated), ``step``, ``collisions`` (one time step),
``run`` (the time loop), ``checkpoint`` (restart files), ``devices`` (ensemble over devices and
processes), ``results`` (:class:`SimulationResult` and its file), ``measure``, ``errors``,
``histograms`` (reductions), ``hcs``, ``diagnostics`` (:func:`throughput`), ``compiles``
(:class:`CompileCounter`).

One compiled program per (scene, ensemble size, event-table sizes, devices): wall speeds, lengths,
time steps, restitution and mass ratios change nothing but data.

Units — one convention for every entry point (:func:`couette`, :func:`usf`, :class:`Params`,
:func:`run_couette`, :func:`run_usf`, :func:`run_hcs`, ``jaxcouette simulate``): the simulation
units of docs/theory.md §9.1, a coherent unit system in which the same keyword means the same number
everywhere (``measure(simulate(*couette(**kw), ...))`` is ``run_couette(**kw, ...)``):

* mass m2 = 1, k_B = 1, mean gas density n̄ = 1; temperatures (``wall_temperature``,
  ``initial_temperature``) in the unit T_u in which ν2 = n2 T2^{1/2} (c = 1); velocities
  (``wall_speed``) in (k_B T_u/m2)^{1/2};
* walls (Couette): ``wall_speed=U`` puts the wall at y = −L/2 ("lower") at −U/2 and the one at
  y = +L/2 ("upper") at +U/2, ``wall_temperature=T`` both at T; ``wall_velocity_lower/upper`` and
  ``wall_temperature_lower/upper`` set one wall each (x-velocities and temperatures in the units
  above; giving both velocities makes ``wall_speed`` optional, and a ``wall_speed`` given as well
  must equal upper − lower);
* time (``dt``, 1/``shear_rate``) in **collision times** 1/ν2(n̄, T_u);
* length (``length``) in (k_B T_u/m2)^{1/2}/ν2(n̄, T_u) = λ/√2, where λ = (2T/m2)^{1/2}/ν2 is the
  gas **mean free path** at the mean density (any T; ``MEAN_FREE_PATH`` = √2): a channel of n
  mean free paths is ``length = n * MEAN_FREE_PATH``. docs/theory.md's runs read as written: B2 is
  ``length=8, wall_speed=20`` (5.66 mean free paths). Hard spheres use the same units (π σ2² = 1/2,
  so their λ = 1/(√2 π n σ²) is also √2).

Only U_w/T_w^{1/2} and L (in mean free paths) matter for the reduced outputs. Needs
``jax_enable_x64`` (the cell sums and accumulators are float64 even with ``precision="float32"``
particles).
"""
from __future__ import annotations

import numpy as np

from .._validate import scalar
from ..models import CollisionModel, get_model
from ..system import System, Tracer
from .collisions import HS_CROSS_SECTION, OPERATORS, BGKDrag, HardSpheres
from .checkpoint import Checkpoint, load_checkpoint
from .compiles import CompileCounter
from .diagnostics import Throughput, throughput
from .errors import ShortRunWarning
from .hcs import HCSResult, homogeneous_cooling, measure_hcs, run_hcs, sonine_a2, sonine_zeta_star
from .measure import (GAS_FIELDS, IMPURITY_FIELDS, Jackknife, Measurement, RunInfo, TheoryComparison,
                      cell_moments, compare_with_theory, jackknife, measure, profiles)
from .params import Params, make_params, physics_keywords, wall_keywords
from .results import SimulationResult, load_result
from .run import member_keys, resume, simulate
from .scene import MEAN_FREE_PATH, SAMPLE_CHOICES, Scene
from .step import SpeciesState, State, StepOutput, init_state, single_step

__all__ = [
    "MEAN_FREE_PATH", "SAMPLE_CHOICES", "Scene", "Params", "make_params", "couette", "usf",
    "OPERATORS", "BGKDrag", "SpeciesState", "State", "StepOutput", "init_state", "single_step",
    "SimulationResult", "simulate", "resume", "load_result", "load_checkpoint", "Checkpoint", "member_keys",
    "Throughput", "throughput", "CompileCounter", "Measurement", "RunInfo", "Jackknife",
    "GAS_FIELDS", "IMPURITY_FIELDS", "measure", "profiles", "cell_moments", "jackknife",
    "TheoryComparison", "compare_with_theory", "run_couette", "run_usf",
    "HardSpheres", "HS_CROSS_SECTION", "HCSResult", "run_hcs", "homogeneous_cooling", "measure_hcs",
    "sonine_a2", "sonine_zeta_star", "System", "Tracer", "ShortRunWarning", "wall_keywords",
]


def _n_impurities(mass_ratio):
    """Impurity species of a mass_ratio argument: none, one number, a list of species, or an
    (ensemble, species) array."""
    if mass_ratio is None:
        return 0
    return int(np.shape(mass_ratio)[-1]) if np.ndim(mass_ratio) else 1


def _needs_drag(model, alpha, alpha12, n_imp):
    m = get_model(model)
    if np.any(np.asarray(alpha, dtype=float) < 1.0):
        return True
    if n_imp == 0:
        return False
    a12 = np.asarray(alpha if alpha12 is None else alpha12, dtype=float)
    return not (isinstance(m, CollisionModel) and m.rho == 1.0 and np.all(a12 == 1.0))


def couette(*, alpha=None, wall_speed=None, length, particles, wall_temperature=1.0, mass_ratio=None,
            size_ratio=None, alpha12=None, impurity_particles=None, model=None, cells=100, dt=0.01,
            sample=SAMPLE_CHOICES, sample_every=5, precision="float64", drag=None,
            collisions="bgk", system=None, velocity_histograms=None, wall_temperature_lower=None,
            wall_temperature_upper=None, wall_velocity_lower=None, wall_velocity_upper=None):
    """Couette flow: ``(Scene, Params)``; every value in simulation units (see the module
    docstring: ``length`` = L, ``dt`` in collision times; run B2 is ``length=8, wall_speed=20``).

    Walls at y = -L/2 ("lower") and +L/2 ("upper"), diffuse: ``wall_speed=U`` moves them at -U/2
    and +U/2, ``wall_temperature=T`` (default 1) sets both temperatures; ``wall_velocity_lower``,
    ``wall_velocity_upper``, ``wall_temperature_lower``, ``wall_temperature_upper`` override one
    wall each (giving both velocities makes ``wall_speed`` optional; a ``wall_speed`` given as
    well must equal upper - lower, else ValueError naming both; temperatures > 0; see
    :func:`~.params.wall_keywords`).

    ``alpha``, ``wall_speed``, ``length``, ``wall_temperature``, the per-wall values and ``dt``
    may be 1-d sequences: an ensemble (one member per entry). ``mass_ratio`` is one number per impurity species (a number:
    one species with scalar impurity results; a sequence: several tracers sharing the gas, one
    result each; an (E, species) array: per member); ``size_ratio``/``alpha12`` broadcast to it
    (``alpha12=None``: α12 = α; ``size_ratio`` default 1, ``model`` default ``"gk"``). ``system``: a
    :class:`~jaxcouette.system.System` in place of ``alpha, model, mass_ratio, size_ratio, alpha12``
    (a keyword given as well must equal the system's value, else ValueError naming both:
    :func:`jaxcouette.system.resolve`). ``impurity_particles`` defaults to
    ``particles``. ``drag`` defaults to "needed by the parameters" (False only for an elastic run).
    ``collisions``: ``"bgk"`` (the kinetic model) or ``"hard_spheres"`` (inelastic hard spheres;
    ``model`` then fixes only the reduction of the results). ``velocity_histograms``: True (or a
    dict of :class:`~jaxcouette.dsmc.histograms.HistogramSettings`) samples the histograms of the
    reduced peculiar velocity in the central 20 % of the cells (``Measurement.velocity_histograms``)."""
    alpha, model, mass_ratio, size_ratio, alpha12 = physics_keywords(system, alpha, model, mass_ratio, size_ratio,
                                                                     alpha12)
    n_imp = _n_impurities(mass_ratio)
    npart = particles if impurity_particles is None else impurity_particles
    if drag is None:
        drag = _needs_drag(model, alpha, alpha12, n_imp)
    scene = Scene(particles=particles, impurities=(npart,) * n_imp, boundary="walls", cells=cells,
                  collisions=collisions, model=model, drag=drag, sample=tuple(sample), sample_every=sample_every,
                  precision=precision, scalar_tracer=n_imp == 1 and np.ndim(mass_ratio) == 0,
                  velocity_histograms=velocity_histograms)
    walls = wall_keywords(wall_speed=wall_speed, wall_temperature=wall_temperature,
                          wall_temperature_lower=wall_temperature_lower, wall_temperature_upper=wall_temperature_upper,
                          wall_velocity_lower=wall_velocity_lower, wall_velocity_upper=wall_velocity_upper)
    params = make_params(n_impurities=n_imp, alpha=alpha, dt=dt, length=length, alpha12=alpha12,
                         mass_ratio=None if mass_ratio is None else np.atleast_1d(mass_ratio),
                         size_ratio=size_ratio, **walls)
    return scene, params


def _threshold_shear_rate(alpha, model, collisions, initial_temperature):
    """a_th of the preset as an imposed shear rate in simulation units (ν at n = 1, T = T0)."""
    scalar("alpha", alpha, 0.0, 1.0, lo_open=True)
    z = float(get_model(model).z(float(alpha)))
    rate = (1.5 * z * (1 + z) ** 2) ** 0.5 * np.sqrt(np.asarray(initial_temperature, dtype=float))
    if collisions == "hard_spheres":  # the preset's nu2 of the hard-sphere gas
        rate = rate * (1.0 + alpha) * get_model(model).K * HS_CROSS_SECTION / np.pi
    return rate


def usf(*, alpha=None, shear_rate=None, particles, length=1.0, initial_temperature=1.0, model=None,
        dt=0.02, sample_every=2, mass_ratio=None, size_ratio=None, alpha12=None, precision="float64",
        drag=None, collisions="bgk", cells=None, system=None, velocity_histograms=None):
    """Homogeneous Lees–Edwards uniform shear flow (docs/theory.md §9.6): ``(Scene, Params)``, in
    simulation units (``shear_rate`` = du_x/dy in 1/time, ``dt`` in collision times).

    ``shear_rate`` defaults to the threshold a_th of the preset times ν(n = 1, T0): the steady
    state from the start. ``cells``: collision slabs of a hard-sphere box (default
    ``particles // 500``, at least 1; the moments stay box-global); BGK boxes have one cell.
    ``mass_ratio``, ``system``, ``velocity_histograms`` (here over the whole box): as in
    :func:`couette`."""
    alpha, model, mass_ratio, size_ratio, alpha12 = physics_keywords(system, alpha, model, mass_ratio, size_ratio,
                                                                     alpha12)
    n_imp = _n_impurities(mass_ratio)
    if shear_rate is None:
        shear_rate = _threshold_shear_rate(alpha, model, collisions, initial_temperature)
    if drag is None:
        drag = _needs_drag(model, alpha, alpha12, n_imp)
    if cells is None:
        cells = max(1, particles // 500) if collisions == "hard_spheres" else 1
    scene = Scene(particles=particles, impurities=(particles,) * n_imp, boundary="lees_edwards",
                  cells=cells, collisions=collisions, model=model, drag=drag, sample_every=sample_every,
                  precision=precision, scalar_tracer=n_imp == 1 and np.ndim(mass_ratio) == 0,
                  velocity_histograms=velocity_histograms)
    params = make_params(n_impurities=n_imp, alpha=alpha, dt=dt, length=length, shear_rate=shear_rate,
                         initial_temperature=initial_temperature, alpha12=alpha12,
                         mass_ratio=None if mass_ratio is None else np.atleast_1d(mass_ratio),
                         size_ratio=size_ratio)
    return scene, params


def run_couette(*, alpha=None, wall_speed=None, length=8.0, particles=40_000, steps=40_000, key=0,
                transient=None, blocks=None, bulk_fraction=0.5, progress=None, devices=None,
                checkpoint=None, checkpoint_every_steps=None, checkpoint_every_seconds=None,
                return_result=False, checkpoint_every=None, **couette_kwargs):
    r"""Couette DSMC run(s) + bulk measurement in one call:
    ``measure(simulate(*couette(**kw), key=, steps=, transient=, blocks=, ...), bulk_fraction=)``.

    Geometry: diffuse plates at y = ±L/2 moving at ±wall_speed/2, both at ``wall_temperature``
    (or each wall its own: ``wall_velocity_lower/upper``, ``wall_temperature_lower/upper``, as in
    :func:`couette`). Every setting means what it means in :func:`couette` (the same keywords give the same run;
    simulation units of the module docstring: ``length`` = L in units of λ/√2, λ the mean free
    path, so docs/theory.md's run B2 is ``length=8`` (the default), and a channel of n mean free paths
    is ``length = n * MEAN_FREE_PATH``; ``dt`` in collision times 1/ν2(n = 1, T = 1)).

    ``alpha``, ``wall_speed``, ``length``, ``wall_temperature``, ``dt`` may be 1-d sequences: the
    members of one ensemble run (one compiled program; ``devices`` spreads them). ``mass_ratio``:
    None (no impurity), a number (scalar impurity fields), or a sequence of several impurity
    species in the same gas (one value each). ``system=``: a :class:`~jaxcouette.system.System`
    instead of ``alpha, model, mass_ratio, size_ratio, alpha12``. ``collisions="hard_spheres"``:
    the same geometry with inelastic hard spheres (``model`` then fixes only the reduction).

    Args:
        particles: gas particles (and particles of each impurity species, unless
            ``impurity_particles``).
        steps: total steps; ``transient`` (default 3/8 of them) are discarded.
        key: int seed or jax PRNG key.
        blocks, bulk_fraction: sampling blocks (error bars) and the bulk window (docs/theory.md §9.4).
        progress: progress lines (None: only on long runs).
        checkpoint: restart-file path. Calling ``run_couette`` again with the same arguments and
            path after a kill resumes the run (bit-identical to an uninterrupted one); another
            run's file is refused (see :func:`simulate`).
        checkpoint_every_steps, checkpoint_every_seconds: how often the restart file is
            written, at chunk boundaries (every 2000 steps at most): at the first boundary after
            every n **steps**, and/or after s **seconds** (0: every chunk); with both, whichever
            comes first; with neither, every 300 s. (The older ``checkpoint_every`` takes only a
            string naming its unit, ``"500 steps"``; a plain number is refused.)
        return_result: also return the :class:`SimulationResult` (as ``(measurement, result)``).
        **couette_kwargs: the rest of :func:`couette` (``wall_temperature, wall_temperature_lower,
            wall_temperature_upper, wall_velocity_lower, wall_velocity_upper, mass_ratio,
            size_ratio, alpha12, impurity_particles, model, cells, dt, sample, sample_every,
            precision, drag, collisions, system, velocity_histograms``).

    Returns:
        :class:`Measurement` (ensemble fields when any setting is a sequence).

    Limits: a bulk exists only when the channel is several mean free paths wide
    (length ≳ 7); for a < a_th (γ < 0) the theory is a principal-value continuation (§6).
    """
    scalar("steps", steps, 1, integer=True)
    if transient is None:
        transient = (3 * steps) // 8
    scene, params = couette(alpha=alpha, wall_speed=wall_speed, length=length, particles=particles,
                            **couette_kwargs)
    res = simulate(scene, params, key=key, steps=steps, transient=transient, blocks=blocks,
                   progress=progress, devices=devices, checkpoint=checkpoint,
                   checkpoint_every_steps=checkpoint_every_steps, checkpoint_every_seconds=checkpoint_every_seconds,
                   checkpoint_every=checkpoint_every)
    m = measure(res, bulk_fraction=bulk_fraction)
    return (m, res) if return_result else m


def run_usf(*, alpha=None, shear_rate=None, particles=20_000, steps=4000, key=0, transient=None,
            blocks=None, progress=None, devices=None, checkpoint=None, checkpoint_every_steps=None,
            checkpoint_every_seconds=None, return_result=False, checkpoint_every=None, **usf_kwargs):
    r"""Homogeneous Lees–Edwards uniform shear flow (docs/theory.md §9.6) + measurement:
    ``measure(simulate(*usf(**kw), key=, steps=, transient=, blocks=, ...))``.

    Every setting means what it means in :func:`usf` (simulation units). The box starts at
    ``initial_temperature`` (default 1); the temperature then evolves until the reduced shear rate
    a = shear_rate/ν(T) is steady, a -> a_th = [(3/2) z (1+z)²]^{1/2}. ``shear_rate`` defaults to
    a_th ν(T0) (steady from the start). ``transient`` defaults to steps // 4. ``devices``,
    ``checkpoint``, ``checkpoint_every_steps``, ``checkpoint_every_seconds``: as in
    :func:`run_couette`.

    Returns:
        :class:`Measurement` (γ = 0; no heat flux).
    """
    scalar("steps", steps, 1, integer=True)
    if transient is None:
        transient = steps // 4
    scene, params = usf(alpha=alpha, shear_rate=shear_rate, particles=particles, **usf_kwargs)
    res = simulate(scene, params, key=key, steps=steps, transient=transient, blocks=blocks,
                   progress=progress, devices=devices, checkpoint=checkpoint,
                   checkpoint_every_steps=checkpoint_every_steps, checkpoint_every_seconds=checkpoint_every_seconds,
                   checkpoint_every=checkpoint_every)
    m = measure(res)
    return (m, res) if return_result else m
