r"""``solve_couette``: the deterministic kinetic solution of the whole Couette channel from the
keywords of ``dsmc.run_couette`` (docs/kinetic.md).

Procedure for every ensemble member (one compiled, ``vmap``-ed program for all of them):

1. a **pilot** solve on the requested grid sizes, with velocity ranges from a generous estimate
   (flow velocities between the walls, T up to max T_w + U²/24) and a loose tolerance;
2. the velocity grids are **designed** from the pilot's temperature and velocity ranges (per
   species, widened by ``margin``); a second pilot if the ranges moved by more than the margin;
3. the **final** solve from the pilot's profiles, to ``tol``;
4. the **error estimate**: the same on a grid coarser by ``refine`` in every direction;
   ``<name>_err`` = |f − f_coarse| / (refine² − 1), the Richardson estimate of the remaining
   discretisation error of a second-order method (not a statistical error).
"""
from __future__ import annotations

import functools
import time

import jax
import jax.numpy as jnp
import numpy as np

from .._config import check_float64
from .._validate import scalar, show
from ..models import model_laws
from ..system import System
from .program import Design, Physics, Start, solve_channel
from .reduce import GAS_FIELDS, IMPURITY_FIELDS
from .result import KineticResult
from .settings import DEFAULT, Discretisation, walls_from_keywords

__all__ = ["solve_couette", "physics_of", "heuristic_design", "pilot_design", "compiled"]

_CHECKS_GAS = ("p_spread",)
_CHECKS_TRACER = ("du_max", "n_ratio_spread", "chi_spread")


@functools.lru_cache(maxsize=32)
def compiled(disc, laws, bulk_fraction, centre_exclusion):
    """The jitted, member-vmapped :func:`~.program.solve_channel` for static settings."""
    fn = functools.partial(solve_channel, disc=disc, laws=laws, bulk_fraction=bulk_fraction,
                           centre_exclusion=centre_exclusion)
    return jax.jit(jax.vmap(fn, in_axes=(0, 0, 0, None)), compiler_options=disc.compiler_options)


def physics_of(*, alpha=None, wall_speed=None, length=8.0, wall_temperature=1.0, wall_temperature_lower=None,
               wall_temperature_upper=None, wall_velocity_lower=None, wall_velocity_upper=None, mass_ratio=None,
               size_ratio=None, alpha12=None, model=None, system=None):
    """(System, Physics with a leading member axis (E,), ensemble: bool) of the keywords; the
    physical keywords beside ``system`` by the one rule (:func:`jaxcouette.system.resolve`: a
    keyword given as well must equal the system's value, else ValueError naming both)."""
    from ..system import resolve

    kw = resolve(system, "kinetic.solve_couette", require=("alpha",), alpha=alpha, model=model,
                 mass_ratio=mass_ratio, size_ratio=size_ratio, alpha12=alpha12)
    if kw["alpha"] is None:
        raise ValueError("alpha: give the gas restitution alpha in (0, 1] (or system=System(...))")
    alpha, model, mass_ratio, size_ratio, alpha12 = (kw[k] for k in ("alpha", "model", "mass_ratio", "size_ratio",
                                                                      "alpha12"))
    al = np.asarray(alpha, dtype=float)
    if al.ndim > 1:
        raise ValueError(f"alpha must be a number or a 1-d sequence (ensemble members), got shape {al.shape}")
    if al.ndim == 0:
        sysm = System.of(alpha=float(al), model=model, mass_ratio=mass_ratio, size_ratio=size_ratio,
                         alpha12=alpha12)
    else:
        if not np.all((al > 0) & (al <= 1)):
            bad = al[np.argmax(~((al > 0) & (al <= 1)))]
            raise ValueError(f"alpha must lie in (0, 1], got {show(bad.item())}")
        sysm = System.of(alpha=float(al[0]), model=model, mass_ratio=mass_ratio, size_ratio=size_ratio,
                         alpha12=alpha12)
    L = np.asarray(length, dtype=float)
    if L.ndim > 1 or not np.all(np.isfinite(L)) or np.any(L <= 0):
        raise ValueError(f"length must be a positive number or a 1-d sequence of them, got {show(length)}")
    u_lo, u_hi, T_lo, T_hi = walls_from_keywords(
        wall_speed=wall_speed, wall_temperature=wall_temperature, wall_temperature_lower=wall_temperature_lower,
        wall_temperature_upper=wall_temperature_upper, wall_velocity_lower=wall_velocity_lower,
        wall_velocity_upper=wall_velocity_upper)
    arrays = [al, L, u_lo, u_hi, T_lo, T_hi]
    ensemble = any(np.ndim(a) == 1 for a in arrays)
    try:
        shape = np.broadcast_shapes(*(np.shape(a) for a in arrays))
    except ValueError:
        raise ValueError("alpha, wall_speed, length and the wall settings given as sequences must have one "
                         f"length (ensemble members), got shapes {[np.shape(a) for a in arrays]}") from None
    E = int(np.prod(shape)) if shape else 1
    b = [np.broadcast_to(a, (E,)).astype(float) for a in arrays]
    al_e, L_e, ulo, uhi, tlo, thi = b
    if system is None and al.ndim == 1 and sysm.tracers:
        a12 = alpha12
        if a12 is None:  # alpha12 = alpha of each member
            a12_e = np.repeat(al_e[:, None], sysm.n_tracers, axis=1)
        else:
            a12_e = np.broadcast_to(np.asarray([t.alpha12 for t in sysm.tracers], float), (E, sysm.n_tracers))
    else:
        a12_e = np.broadcast_to(np.asarray([t.alpha12 for t in sysm.tracers], float).reshape(1, -1),
                                (E, sysm.n_tracers))
    mu = np.broadcast_to(np.asarray([t.mass_ratio for t in sysm.tracers], float).reshape(1, -1), (E, sysm.n_tracers))
    om = np.broadcast_to(np.asarray([t.size_ratio for t in sysm.tracers], float).reshape(1, -1), (E, sysm.n_tracers))
    _, rho = model_laws(sysm.model)
    phys = Physics(alpha=al_e, length=L_e, u_walls=np.stack([ulo, uhi], -1), T_walls=np.stack([tlo, thi], -1),
                   mass_ratio=np.ascontiguousarray(mu), size_ratio=np.ascontiguousarray(om),
                   alpha12=np.ascontiguousarray(a12_e), rho=np.full((E,), float(rho)))
    return sysm, phys, ensemble


def heuristic_design(phys):
    """Velocity ranges for the first pilot solve, per member: flow velocities between the walls,
    temperatures from min T_w / 2 to 1.5 (max T_w + ΔU²/(24 max(1, (L/4)^1.3))) — viscous heating
    against the walls' cooling: within a factor 1.3 of the hottest cell of the solutions at
    U_w/T_w^½ = 10…80, L = 4…32 (a pilot that finds more is repeated on its ranges)."""
    u = np.asarray(phys.u_walls)
    T = np.asarray(phys.T_walls)
    L = np.asarray(phys.length, dtype=float)
    dU = u[:, 1] - u[:, 0]
    lo = 0.5 * T.min(1)
    hi = 1.5 * (T.max(1) + dU ** 2 / (24.0 * np.maximum(1.0, (L / 4.0) ** 1.3)))
    S = phys.mass_ratio.shape[1]
    f = lambda v: np.repeat(v[:, None], S + 1, axis=1)  # noqa: E731
    return Design(u.min(1), u.max(1), f(lo), f(hi))


def centres(length, K):
    """Cell centres (E, K) of every member (numpy)."""
    L = np.asarray(length, dtype=float)[:, None]
    return -0.5 * L + (np.arange(K) + 0.5) * (L / K)


def _heuristic_start(phys, K):
    E = phys.alpha.shape[0]
    y = centres(phys.length, K)
    u = np.asarray(phys.u_walls)
    T = np.asarray(phys.T_walls)
    x = y / phys.length[:, None]  # -1/2..1/2
    ux = 0.8 * (u[:, :1] + (u[:, 1:] - u[:, :1]) * (x + 0.5))
    dU = u[:, 1] - u[:, 0]
    Tw = T[:, :1] + (T[:, 1:] - T[:, :1]) * (x + 0.5)
    Tp = Tw + (dU ** 2 / 60.0)[:, None] * (1.0 - 4.0 * x * x) + 0.1 * T.mean(1, keepdims=True)
    n = 1.0 / Tp
    n = n / n.mean(1, keepdims=True)
    S = phys.mass_ratio.shape[1]
    del E
    c = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
    return Start(c(n), c(ux), c(Tp), c(np.repeat(Tp[:, None, :], S, axis=1)))


def _design_from(sol, phys, margin):
    """Design ranges from a solution's profiles (and the walls), widened by ``margin``."""
    T = np.asarray(sol.gas.T)
    u = np.asarray(sol.gas.ux)
    Tw = np.asarray(phys.T_walls)
    uw = np.asarray(phys.u_walls)
    lo = [np.minimum(T.min(1), Tw.min(1)) / margin]
    hi = [np.maximum(T.max(1), Tw.max(1)) * margin]
    if sol.tracers is not None:
        T1 = np.asarray(sol.tracers.T)  # (E, S, K)
        lo += list(np.moveaxis(np.minimum(T1.min(2), Tw.min(1)[:, None]) / margin, 1, 0))
        hi += list(np.moveaxis(np.maximum(T1.max(2), Tw.max(1)[:, None]) * margin, 1, 0))
    umin = np.minimum(u.min(1), uw.min(1))
    umax = np.maximum(u.max(1), uw.max(1))
    return Design(umin, umax, np.stack(lo, 1), np.stack(hi, 1))


def _start_from(sol, y_from, y_to):
    g = sol.gas
    interp = lambda q: np.stack([np.interp(yt, yf, qq) for yt, yf, qq in zip(y_to, y_from, np.asarray(q))])  # noqa: E731
    n, ux, T = interp(g.n), interp(g.ux), interp(g.T)
    if sol.tracers is not None:
        T1 = np.asarray(sol.tracers.T)
        T1 = np.stack([np.stack([np.interp(yt, yf, t) for t in tt]) for yt, yf, tt in zip(y_to, y_from, T1)])
    else:
        T1 = np.zeros((n.shape[0], 0, n.shape[1]))
    return Start(n, ux, T, T1)


def _check_resolution(sol, phys):
    """Warn when, near the wall velocities, the v_x spacing of a species' grid exceeds twice the
    thermal speed (T_w/m)^{1/2} of the coldest wall: the wall emission is then not resolved
    (increase ``vx``)."""
    import warnings

    vx = np.asarray(sol.grids.vx)  # (E, 1 + S, nx)
    masses = np.concatenate([np.ones((vx.shape[0], 1)), np.asarray(phys.mass_ratio, float)], 1)
    sw = np.sqrt(np.asarray(phys.T_walls).min(1))[:, None] / np.sqrt(masses)  # (E, 1 + S)
    uw = np.asarray(phys.u_walls)
    worst = (0.0, 0, 0)
    for e in range(vx.shape[0]):
        for s_ in range(vx.shape[1]):
            v = vx[e, s_]
            near = np.zeros(v.size - 1, bool)
            mid = 0.5 * (v[1:] + v[:-1])
            for u in uw[e]:
                near |= np.abs(mid - u) < 3 * sw[e, s_]
            if near.any():
                r = float(np.max(np.diff(v)[near]) / sw[e, s_])
                if r > worst[0]:
                    worst = (r, e, s_)
    if worst[0] > 2.0:
        r, e, s_ = worst
        who = "the gas" if s_ == 0 else f"tracer {s_ - 1}"
        warnings.warn(f"vx = {vx.shape[-1]}: near the wall velocities the v_x spacing of {who}'s grid is {r:.1f} "
                      f"thermal speeds of the coldest wall (member {e}); the wall emission is not resolved — "
                      f"increase vx", stacklevel=3)


def _covered(design, new):
    """The pilot's design covered the ranges the new design asks for."""
    return bool(np.all(np.asarray(new.T_hi) <= np.asarray(design.T_hi))
                and np.all(np.asarray(new.T_lo) >= np.asarray(design.T_lo)))


def _run(phys, design, start, tol, disc, laws, bulk_fraction, centre_exclusion):
    """The compiled program on every member, in calls of at most ``disc.members_per_call`` members
    (the last call padded with copies of its last member, so that every call has one shape)."""
    fn = compiled(disc, laws, float(bulk_fraction), float(centre_exclusion))
    E = int(np.shape(phys.alpha)[0])
    c = min(E, disc.members_per_call)
    outs = []
    for lo in range(0, E, c):
        idx = np.minimum(np.arange(lo, lo + c), E - 1)
        args = jax.tree_util.tree_map(lambda x: jnp.asarray(np.asarray(x)[idx]), (phys, design, start))
        out = fn(*args, jnp.asarray(tol, dtype=float))
        n = min(c, E - lo)
        outs.append(jax.tree_util.tree_map(lambda x: np.asarray(x)[:n], out))
    if len(outs) == 1:
        return outs[0]
    return jax.tree_util.tree_map(lambda *xs: np.concatenate(xs, axis=0), *outs)


def pilot_design(disc, phys, laws, bulk_fraction=0.5, centre_exclusion=0.2, progress=False, label="", sweeps=None):
    """Velocity-grid design and initial profiles from pilot solve(s) on the grid sizes of ``disc``
    (see the module): ``(design, start)``; a pilot whose grid did not cover the ranges it found
    is repeated on the new ranges (at most 3 pilots). ``sweeps``: a list to which each pilot's
    sweep counts (one per member) are appended."""
    K = disc.cells
    y = centres(phys.length, K)
    t0 = time.perf_counter()
    design = heuristic_design(phys)
    start = _heuristic_start(phys, K)
    for pilots in range(1, 4):
        pilot = _run(phys, design, start, disc.pilot_tol, disc, laws, bulk_fraction, centre_exclusion)
        if sweeps is not None:
            sweeps.append(np.asarray(pilot.iterations))
        new = _design_from(pilot, phys, disc.margin)
        start = _start_from(pilot, y, y)
        covered = _covered(design, new)
        design = new
        if covered:
            break
    if progress:
        print(f"[kinetic] {label}{pilots} pilot solve(s), design T_gas = [{np.min(design.T_lo[:, 0]):.3g}, "
              f"{np.max(design.T_hi[:, 0]):.3g}] ({time.perf_counter() - t0:.1f} s)", flush=True)
    return design, start


def _solve_on(disc, phys, laws, bulk_fraction, centre_exclusion, design=None, start=None, progress=False,
              sweeps=None):
    """Pilot(s) + final solve on one discretisation. Returns (solution, design, seconds, y);
    ``sweeps``: a list to which the pilots' and the extra solves' sweep counts are appended (the
    final solve's are ``solution.iterations``)."""
    K = disc.cells
    y = centres(phys.length, K)
    t0 = time.perf_counter()
    if design is None:
        design, start = pilot_design(disc, phys, laws, bulk_fraction, centre_exclusion, progress=progress,
                                     sweeps=sweeps)
    elif start is None:
        start = _heuristic_start(phys, K)
    sol = _run(phys, design, start, disc.tol, disc, laws, bulk_fraction, centre_exclusion)
    for _ in range(2):  # the final solution must lie inside the ranges its grids were built for
        found = _design_from(sol, phys, 1.0)
        if _covered(design, found):
            break
        design = _design_from(sol, phys, disc.margin)
        if sweeps is not None:
            sweeps.append(np.asarray(sol.iterations))
        sol = _run(phys, design, _start_from(sol, y, y), disc.tol, disc, laws, bulk_fraction, centre_exclusion)
    return sol, design, time.perf_counter() - t0, y


def solve_couette(*, alpha=None, wall_speed=None, length=8.0, wall_temperature=1.0, wall_temperature_lower=None,
                  wall_temperature_upper=None, wall_velocity_lower=None, wall_velocity_upper=None, mass_ratio=None,
                  size_ratio=None, alpha12=None, model=None, system=None, discretisation=None, error_estimate=True,
                  bulk_fraction=0.5, centre_exclusion=0.2, progress=False):
    r"""Steady Couette flow of the kinetic model (gas + tracer species), solved deterministically in
    the whole channel, walls and Knudsen layers included.

    Physics and geometry take the keywords of :func:`jaxcouette.dsmc.run_couette`, in the same
    simulation units (docs/theory.md §9.1: mean gas density 1, temperature unit = default wall
    temperature, lengths in λ/√2; run B2 is ``length=8, wall_speed=20``): ``alpha`` or
    ``system=``, ``model``, ``wall_speed``, ``length``, ``wall_temperature`` and the per-wall
    overrides ``wall_temperature_lower``, ``wall_temperature_upper``, ``wall_velocity_lower``,
    ``wall_velocity_upper``, ``mass_ratio`` (None, a number, or one per tracer species),
    ``size_ratio``, ``alpha12``. ``alpha``, ``length`` and the wall settings may be 1-d sequences
    (ensemble members, solved together by one ``vmap``-ed program).

    The kinetic equations are those the DSMC simulates (:class:`jaxcouette.dsmc.BGKDrag`): gas BGK
    relaxation at ν = n T^{1/2} plus drag ζ = z ν; tracers relax at β(χ)ν2 towards f12 (u12, T12 of
    docs/theory.md §1.2) with drag z1(χ)ν2, driven by the converged gas (tracers never act on it).

    Args:
        discretisation: a :class:`~jaxcouette.kinetic.Discretisation` (default
            :data:`~jaxcouette.kinetic.DEFAULT`).
        error_estimate: also solve on the grid coarser by ``discretisation.refine`` and report
            ``<name>_err`` = |f − f_coarse|/(refine² − 1), an estimate of the discretisation error of
            each bulk field (not a noise estimate; NaN when False).
        bulk_fraction, centre_exclusion: the bulk window and the heat-flux fit exclusion of the
            DSMC measurement (docs/theory.md §9.3).
        progress: print what is being solved.

    Returns:
        :class:`~jaxcouette.kinetic.KineticResult` with the field names of
        :class:`jaxcouette.dsmc.Measurement`, the profiles across the channel, the velocity
        distributions, the system and the settings.
    """
    check_float64()
    disc = DEFAULT if discretisation is None else discretisation
    if not isinstance(disc, Discretisation):
        raise ValueError(f"discretisation must be a kinetic.Discretisation, got {type(disc).__name__}")
    scalar("bulk_fraction", bulk_fraction, 0.0, 1.0, lo_open=True)
    scalar("centre_exclusion", centre_exclusion, 0.0, 1.0, hi_open=True)
    sysm, phys, ensemble = physics_of(alpha=alpha, wall_speed=wall_speed, length=length,
                                      wall_temperature=wall_temperature, wall_temperature_lower=wall_temperature_lower,
                                      wall_temperature_upper=wall_temperature_upper,
                                      wall_velocity_lower=wall_velocity_lower, wall_velocity_upper=wall_velocity_upper,
                                      mass_ratio=mass_ratio, size_ratio=size_ratio, alpha12=alpha12, model=model,
                                      system=system)
    mdl, _ = model_laws(sysm.model)
    E = phys.alpha.shape[0]
    if progress:
        print(f"[kinetic] {E} channel(s), {sysm.n_tracers} tracer species, grid {disc.cells} cells x "
              f"{disc.vx} v_x x {disc.vy} v_y", flush=True)
    t0 = time.perf_counter()
    before = []
    sol, design, secs, y = _solve_on(disc, phys, mdl, bulk_fraction, centre_exclusion, progress=progress,
                                     sweeps=before)
    _check_resolution(sol, phys)
    errs = None
    coarse_info = None
    if error_estimate:
        dc = disc.coarser()
        yc = centres(phys.length, dc.cells)
        start = _start_from(sol, y, yc)
        csol, _, csecs, _ = _solve_on(dc, phys, mdl, bulk_fraction, centre_exclusion, design=design, start=start)
        ratio = (disc.cells / dc.cells + disc.vx / dc.vx + disc.vy / dc.vy) / 3.0
        errs = {k: np.abs(np.asarray(sol.fields[k]) - np.asarray(csol.fields[k])) / (ratio ** 2 - 1.0)
                for k in GAS_FIELDS + IMPURITY_FIELDS if k in sol.fields}
        coarse_info = dict(discretisation=dc.to_dict(), seconds=csecs,
                           iterations=np.asarray(csol.iterations).tolist(), refine_ratio=ratio)
    total = time.perf_counter() - t0
    info = dict(seconds=total, seconds_fine=secs, iterations=np.asarray(sol.iterations),
                pilot_iterations=[b.tolist() for b in before],
                sweeps_total=np.asarray(sol.iterations) + sum(before, np.zeros_like(np.asarray(sol.iterations))),
                residual=np.asarray(sol.residual), error_grid=coarse_info)
    if progress:
        print(f"[kinetic] solved in {total:.1f} s (sweeps per member: {np.asarray(sol.iterations).tolist()})",
              flush=True)
    return KineticResult.build(sol, errs, sysm, phys, design, disc, ensemble, y, info,
                               dict(bulk_fraction=float(bulk_fraction), centre_exclusion=float(centre_exclusion)))
