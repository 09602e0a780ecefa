r"""Homogeneous cooling state (HCS) by DSMC: the cooling rate ζ*, the cumulant a2 and the tracer
temperature ratio χ.

A periodic box without shear (the Lees–Edwards scene with shear rate 0; collision partners within
``cells`` slabs of the box, which changes nothing in a homogeneous state) at temperature T0 = 1 and
mean density n = 1. Every step the collision stage removes energy; the gas energy (peculiar
velocities, float64) is measured before and after the step, and then *all* velocities (gas and
tracers) are rescaled about the gas mean velocity by the same factor back to the gas energy before
the step. This is the HCS in its scaled form (the time-dependent state seen in units of the thermal
speed: the rescaling is a change of the time variable, so the scaled distribution and T1/T2 are
those of the freely cooling state). Per step

.. math::

    \zeta^*_{\rm step} = \frac{\ln(E_{\rm before}/E_{\rm after})}{\Delta t\,\nu_0},\qquad
    \nu_0 = p/\eta_0,\quad \eta_0 = \frac{5}{16\sigma^2}\Big(\frac{mT}{\pi}\Big)^{1/2},

with n = 1 and T the gas temperature before the step, and after the transient

.. math::

    a_2 = \frac{3}{5}\frac{\langle c^4\rangle}{\langle c^2\rangle^2} - 1,\qquad
    \chi = T_1/T_2 ,\quad T_s = m_s\langle |\mathbf v - \mathbf u_2|^2\rangle_s/3.

Error bars: the analysis of :mod:`jaxcouette.dsmc.errors` over ``blocks`` equal time blocks (the
delete-one-block pseudo-values of each estimate, their autocorrelation with an automatic window;
``*_neff`` effective independent samples; a :class:`~jaxcouette.dsmc.errors.ShortRunWarning` when
a run is too short to estimate its own error) — the same as :func:`~jaxcouette.dsmc.measure`.

It runs on the one DSMC driver: :func:`homogeneous_cooling` builds the scene (``Scene.hcs``: the
rescaling and the observables are part of the step, :func:`~jaxcouette.dsmc.step.hcs_rescale`) and
its params, :func:`~jaxcouette.dsmc.simulate` runs it — so an HCS run has ensembles (sequences of
α, Δt, ...), devices, restart files and velocity histograms like any other scene — and
:func:`measure_hcs` reduces the result; :func:`run_hcs` is the three in one call.

Limits: the time step enters as O(Δt) in the energy loss of one step (the default Δt = 0.02 in
units of 1/(n T0^{1/2}) is about 2 % of a hard-sphere collision time); N particles per box give
a2 to O(1/N) (the finite-N bias of the HCS, tiny here); ``collisions="bgk"`` runs the kinetic model
(exact Maxwellian HCS: ζ* = (5/12)(1 − α²), a2 = 0, any preset) as a check.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .._config import check_float64
from .._validate import choice, scalar
from . import errors as _errors
from .collisions import OPERATORS
from .histograms import reduce_histograms
from .measure import jackknife
from .params import make_params, physics_keywords
from .run import simulate
from .scene import Scene

__all__ = ["HCSResult", "homogeneous_cooling", "measure_hcs", "run_hcs", "sonine_a2", "sonine_zeta_star"]


def sonine_a2(alpha, d=3):
    r"""First-Sonine HCS cumulant of inelastic hard spheres (van Noije & Ernst 1998):
    a2 = 16(1−α)(1−2α²)/[9 + 24d − α(41 − 8d) + 30(1−α)α²] (d = 3: denominator 81 − 17α + 30α²(1−α))."""
    a = np.asarray(alpha, dtype=float)
    return 16 * (1 - a) * (1 - 2 * a * a) / (9 + 24 * d - a * (41 - 8 * d) + 30 * (1 - a) * a * a)


def sonine_zeta_star(alpha):
    r"""First-Sonine HCS cooling rate ζ* = ζ/ν0 = (5/12)(1 − α²)(1 + 3a2/16), 3-d hard spheres."""
    a = np.asarray(alpha, dtype=float)
    return 5.0 / 12.0 * (1 - a * a) * (1 + 3.0 * sonine_a2(a) / 16.0)


class HCSResult(NamedTuple):
    """Output of :func:`measure_hcs` / :func:`run_hcs`: reduced cooling rate ζ* = ζ/ν0, the fourth
    cumulant a2, and (with tracers) χ = T1/T2 — one value per tracer species (a float for a single
    tracer given as a number; None without tracers) — each with its error
    (:mod:`~jaxcouette.dsmc.errors`); the block values (``blocks`` rows: ζ*, a2, χ...), the
    schedule and timings; the effective independent samples behind each error
    (``zeta_star_neff``, ``a2_neff``, ``chi_neff``); ``velocity_histograms`` (opt-in, as
    :attr:`~jaxcouette.dsmc.Measurement.velocity_histograms`, over the whole box) and the run's
    ``params``. An ensemble run has one value per member (leading axis) in every value field."""

    zeta_star: Any
    zeta_star_err: Any
    a2: Any
    a2_err: Any
    chi: Any
    chi_err: Any
    block_values: Any
    steps: int
    transient: int
    particles: int
    wall_time: float
    compile_time: float
    budgets: tuple
    zeta_star_neff: Any = None
    a2_neff: Any = None
    chi_neff: Any = None
    velocity_histograms: Any = None
    params: Any = None


def homogeneous_cooling(*, alpha=None, particles, collisions="hard_spheres", mass_ratio=None, size_ratio=None,
                        alpha12=None, impurity_particles=None, dt=0.02, cells=None, model=None,
                        precision="float64", system=None, velocity_histograms=None):
    r"""The HCS box: ``(Scene, Params)`` for :func:`~jaxcouette.dsmc.simulate` (reduce the result
    with :func:`measure_hcs`). The keywords are those of :func:`run_hcs`; ``alpha``, ``dt`` may
    be 1-d sequences (ensemble members), ``mass_ratio`` one number per tracer species (or an
    (E, species) array), ``velocity_histograms`` samples the reduced peculiar velocity over the box."""
    alpha, model, mass_ratio, size_ratio, alpha12 = physics_keywords(system, alpha, model, mass_ratio, size_ratio,
                                                                     alpha12)
    choice("collisions", collisions, tuple(OPERATORS))
    scalar("particles", particles, 2, integer=True)
    if cells is None:
        cells = max(1, particles // 500)
    scalar("cells", cells, 1, integer=True)
    n_imp = 0 if mass_ratio is None else (int(np.shape(mass_ratio)[-1]) if np.ndim(mass_ratio) else 1)
    npart = particles if impurity_particles is None else impurity_particles
    scene = Scene(particles=particles, impurities=(npart,) * n_imp, boundary="lees_edwards",
                  cells=cells, collisions=collisions, model=model, drag=True, sample=("density",),
                  sample_every=1, precision=precision, hcs=True,
                  scalar_tracer=n_imp == 1 and np.ndim(mass_ratio) == 0, velocity_histograms=velocity_histograms)
    params = make_params(n_impurities=n_imp, alpha=alpha, dt=dt, length=1.0, shear_rate=0.0,
                         initial_temperature=1.0, alpha12=alpha12,
                         mass_ratio=None if mass_ratio is None else np.atleast_1d(mass_ratio),
                         size_ratio=size_ratio)
    return scene, params


def _estimates(X):
    """(ζ*, a2, χ_j...) of block means X (B, 3 + T): mean ζ*, <c²>, <c⁴>, T_j/T2."""
    m = X.mean(axis=0)
    return np.concatenate([[m[0], 0.6 * m[2] / m[1] ** 2 - 1.0], m[3:]])


def measure_hcs(result) -> HCSResult:
    """ζ*, a2, χ with their errors from the result of an HCS scene (``Scene.hcs``; see the module
    docstring): the block means of the step observables, the delete-one-block analysis of
    :func:`~jaxcouette.dsmc.jackknife` per member (a ShortRunWarning names the estimates with
    fewer than 20 effective samples)."""
    scene = result.scene
    if not getattr(scene, "hcs", False) or result.hcs is None:
        raise ValueError("result: measure_hcs needs the result of a homogeneous-cooling scene (Scene.hcs, "
                         "dsmc.homogeneous_cooling); use dsmc.measure for Couette and USF runs")
    n_imp = scene.n_impurities
    block_len = result.samples_per_block * scene.sample_every
    lead = result.ensemble_shape
    R_all = np.asarray(result.hcs, dtype=float).reshape((-1,) + np.shape(result.hcs)[-2:]) / block_len
    names = ["zeta_star", "a2"] + [f"chi[{j}]" for j in range(n_imp)]
    full, err, neff, short, bv = [], [], [], [], []
    for R in R_all:  # (B, 3 + T) per member; equal blocks: the mean of the block means is the run's
        jk = jackknife(lambda S, nb: {"v": _estimates(S["R"][None] / nb)}, {"R": R})
        full.append(jk.value["v"])
        err.append(jk.error["v"])
        neff.append(jk.neff["v"])
        short.append(jk.too_short["v"])
        bv.append(np.stack([_estimates(R[b:b + 1]) for b in range(R.shape[0])]))
    B = R_all.shape[1]
    full, err, neff, short, bv = (np.stack(x).reshape(lead + np.shape(x[0])) for x in (full, err, neff, short, bv))
    _errors.warn_if_too_short({k: short[..., i] for i, k in enumerate(names)},
                              {k: neff[..., i] for i, k in enumerate(names)}, what=f"HCS run ({B} blocks)")
    out = lambda x: float(x) if not lead else np.asarray(x)  # noqa: E731
    chi = chi_err = chi_neff = None
    if n_imp:
        chi, chi_err, chi_neff = (np.asarray(x[..., 2:]) for x in (full, err, neff))
        if scene.scalar_tracer:
            chi, chi_err, chi_neff = (out(x[..., 0]) for x in (chi, chi_err, chi_neff))
    hist = None
    if result.histograms is not None:
        hist = reduce_histograms(scene, result.histograms, lead)
    return HCSResult(out(full[..., 0]), out(err[..., 0]), out(full[..., 1]), out(err[..., 1]), chi, chi_err,
                     bv, int(result.steps), int(result.transient), int(scene.particles), float(result.wall_time),
                     float(result.compile_time), tuple(result.budgets), out(neff[..., 0]), out(neff[..., 1]),
                     chi_neff, hist, result.params)


def run_hcs(*, alpha=None, particles, steps, key, collisions="hard_spheres", mass_ratio=None,
            size_ratio=None, alpha12=None, impurity_particles=None, transient=None, blocks=None,
            dt=0.02, cells=None, model=None, chunk_steps=2000, precision="float64",
            tables=None, system=None, devices=None, checkpoint=None, checkpoint_every_steps=None,
            checkpoint_every_seconds=None, velocity_histograms=None, progress=None,
            return_result=False) -> HCSResult:
    r"""DSMC of the homogeneous cooling state: ζ* = ζ/ν0, a2 and (with tracers) χ = T1/T2 —
    ``measure_hcs(simulate(*homogeneous_cooling(**kw), key=, steps=, ...))``.

    Args:
        alpha: gas restitution α in (0, 1] (a 1-d sequence: ensemble members, one value each in
            every result field).
        particles: gas particles (>= 10 per collision cell for hard spheres).
        steps: total steps; ``transient`` (default steps // 5) are discarded.
        key: int seed or jax PRNG key (same key → same bits).
        collisions: ``"hard_spheres"`` (Boltzmann / Boltzmann–Lorentz) or ``"bgk"`` (kinetic model).
        mass_ratio: μ = m1/m2 of a tracer (a number), several tracers (a sequence), or None.
        size_ratio: ω = σ1/σ2 (> 0), one per tracer or one for all; alpha12: α12 in (0, 1]
            (None: α12 = α).
        impurity_particles: particles per tracer species (default ``particles``).
        blocks: time blocks of the error analysis (>= 32 for a meaningful autocorrelation; None:
            64, or one per sampled step when there are fewer).
        dt: time step in collision times 1/ν2(n = 1, T0 = 1) (the simulation units of every DSMC
            entry point, :mod:`jaxcouette.dsmc`); a sequence: ensemble members.
        cells: collision cells (slabs; default particles // 500, at least 1). Homogeneous: any
            partition is valid; more cells only make the candidate rounds shorter.
        model: preset of the reduction ("gk"/"viscosity"); ζ*, a2, χ do not depend on it for hard
            spheres (ν0 is the elastic hard-sphere value), nor for BGK.
        chunk_steps: steps per call of the compiled program (changes no bit).
        precision: "float64" or "float32" particles.
        tables: initial event-table rows (collision, wall) (default: estimated); a speed knob that
            changes no result (``HCSResult.budgets`` of an earlier run reuses its program).
        system: a :class:`~jaxcouette.system.System` in place of ``alpha, model, mass_ratio,
            size_ratio, alpha12``.
        devices, checkpoint, checkpoint_every_steps, checkpoint_every_seconds, progress: as in
            :func:`~jaxcouette.dsmc.simulate` (the same call again after a kill resumes from the
            restart file, bit-identical).
        velocity_histograms: True (or a dict of settings) samples the histograms of the reduced
            peculiar velocity over the box (``HCSResult.velocity_histograms``).
        return_result: also return the :class:`~jaxcouette.dsmc.SimulationResult`.

    Returns:
        :class:`HCSResult` (``(HCSResult, SimulationResult)`` with ``return_result``). One
        compiled program per (particles, tracers, cells, table sizes, ensemble size, devices):
        α, α12, μ, ω, Δt are data.
    """
    check_float64()
    scene, params = homogeneous_cooling(alpha=alpha, particles=particles, collisions=collisions,
                                        mass_ratio=mass_ratio, size_ratio=size_ratio, alpha12=alpha12,
                                        impurity_particles=impurity_particles, dt=dt, cells=cells, model=model,
                                        precision=precision, system=system, velocity_histograms=velocity_histograms)
    scalar("steps", steps, 1, integer=True)
    scalar("chunk_steps", chunk_steps, 1, integer=True)
    if transient is None:
        transient = steps // 5
    scalar("transient", transient, 0, steps - 1, integer=True)
    if blocks is None:
        blocks = max(2, min(64, steps - transient))
    scalar("blocks", blocks, 2, integer=True)
    if (steps - transient) // blocks < 1:
        raise ValueError(f"steps: steps - transient = {steps - transient} is less than blocks = {blocks}")
    if tables is not None:
        tables = tuple(int(scalar("tables", t, 1, integer=True)) for t in tables)
        if len(tables) != 2:
            raise ValueError(f"tables must be (collision rows, wall rows), got {tables!r}")
    res = simulate(scene, params, key=key, steps=steps, transient=transient, blocks=blocks, progress=progress,
                   chunk_steps=chunk_steps, devices=devices, checkpoint=checkpoint,
                   checkpoint_every_steps=checkpoint_every_steps, checkpoint_every_seconds=checkpoint_every_seconds,
                   tables=tables)
    h = measure_hcs(res)
    return (h, res) if return_result else h
