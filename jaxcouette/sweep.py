r"""Sweeps of the theory over shear rates: the tables behind ``jaxcouette sweep``, the figures and
the examples (one copy of each).

* :func:`shear_grid` — shear rates from just above the critical :math:`a_c` (or a given
  :math:`a_{min}`) to :math:`a_{max}`, optionally clustered near :math:`a_c` (where γ(a) has a vertical
  tangent) and always containing :math:`a_{th}` exactly (the joint of the two branches);
* :func:`gas_table`, :func:`impurity_table` — every field of :class:`~jaxcouette.GasSolution` /
  :class:`~jaxcouette.ImpuritySolution` as numpy columns (one solve for the whole grid; several mass
  ratios broadcast in one call); :func:`theory_table` — both for a :class:`~jaxcouette.System`.

Every function takes ``system=`` in place of the physical keywords (:func:`jaxcouette.system.resolve`);
the values come from :func:`jaxcouette.theory_at`, the one evaluation of the theory at a system.

All values are dimensionless, as in the solvers; NaN (with the ``result`` column) where a point has
no solution.
"""
from __future__ import annotations

import numpy as np

__all__ = ["GAS_COLUMNS", "IMPURITY_COLUMNS", "shear_grid", "gas_table", "impurity_table", "theory_table",
           "write_table"]

GAS_COLUMNS = ("gamma", "eta", "Pxx", "Pyy", "Pzz", "N", "M", "kappa", "phi", "ambiguity", "result")
IMPURITY_COLUMNS = ("chi", "eta1", "N1", "M1", "Pxx1", "Pyy1", "Pzz1", "kappa1", "phi1", "result")


def shear_grid(*, alpha=None, z=None, model=None, a_min=None, a_max=2.0, points=200, cluster=False,
               with_threshold=True, system=None):
    """Shear rates for a sweep, and the :class:`~jaxcouette.CriticalPoint` of the gas.

    Args:
        alpha, z, model: the gas (as in :func:`~jaxcouette.solve_gas`; scalars); or ``system``.
        a_min: smallest shear rate (default: a_c (1 + 1e-6), just above the critical point).
        a_max: largest shear rate (> a_min).
        points: number of shear rates (>= 2).
        cluster: space the points as a_min + (a_max − a_min) s², s uniform (dense near a_c).
        with_threshold: add a_th when it lies inside the range (the joint of the two branches).

    Returns:
        ``(a, critical_point)``: a sorted numpy array and the CriticalPoint (a_th, γ_c, a_c).
    """
    from ._validate import scalar
    from .critical import critical_point

    from .system import resolve

    points = scalar("points", points, 2, integer=True)
    alpha, z, model = resolve(system, "shear_grid", alpha=alpha, z=z, model=model).values()
    cp = critical_point(alpha=alpha, z=z, model=model)
    ac, ath = float(cp.a_c), float(cp.a_th)
    lo = ac * (1 + 1e-6) if a_min is None else scalar("a_min", a_min, 0.0)
    hi = scalar("a_max", a_max, 0.0)
    if not hi > lo:
        raise ValueError(f"a_max must exceed a_min = {lo:.6g}, got {hi!r}")
    s = np.linspace(0.0, 1.0, points)
    a = lo + (hi - lo) * (s**2 if cluster else s)
    if with_threshold and lo < ath < hi:
        a = np.unique(np.concatenate([a, [ath]]))
    return a, cp


def _system(system, where, **kw):
    """The System of a table: ``system``, or the one of the keywords (the one rule beside it)."""
    from .system import System, resolve

    v = resolve(system, where, **kw)
    if system is not None:
        return system if "mass_ratio" in kw else system.gas()
    return System.of(**v)


def _gas_columns(a, g):
    out = {"a": a, "a2": a**2, "branch": np.where(a >= np.asarray(g.a_th), 1.0, -1.0)}
    out.update({k: np.asarray(getattr(g, k), dtype=float) for k in GAS_COLUMNS})
    return out


def _impurity_columns(imp, mus):
    out = {}
    for j, mu in enumerate(mus):
        for k in IMPURITY_COLUMNS:
            out[f"{k}_mu{mu:g}"] = np.asarray(getattr(imp, k)[:, j], dtype=float)
    if len(mus) == 1:
        out.update({k: out[f"{k}_mu{mus[0]:g}"] for k in IMPURITY_COLUMNS})
    return out


def _species(system):
    """The system with its tracers on a species axis (a scalar tracer as one species)."""
    import dataclasses

    return dataclasses.replace(system, scalar_tracer=False) if system.scalar_tracer else system


def gas_table(a, *, alpha=None, z=None, model=None, rule="default", system=None):
    """:func:`~jaxcouette.solve_gas` on ``a`` as a dict of numpy columns ``a, a2, branch`` (+1 for
    γ >= 0, −1 on the continuation) and :data:`GAS_COLUMNS` (NaN where there is no solution)."""
    from .theory import theory_at

    a = np.asarray(a, dtype=float)
    s = _system(system, "gas_table", alpha=alpha, z=z, model=model)
    return _gas_columns(a, theory_at(a, system=s.gas(), rule=rule).gas)


def impurity_table(a, *, alpha=None, mass_ratio=None, alpha12=None, size_ratio=None, model=None, rule="default",
                   system=None):
    """:func:`~jaxcouette.solve_impurity` on ``a`` for one or several mass ratios (one broadcast
    solve) as numpy columns ``<field>_mu<μ>`` for the fields of :data:`IMPURITY_COLUMNS`; with one
    mass ratio also the plain names. ``size_ratio``, ``alpha12``: a number or one per mass ratio."""
    from .theory import theory_at

    a = np.asarray(a, dtype=float)
    if system is None and mass_ratio is not None:
        mus = np.atleast_1d(np.asarray(mass_ratio, dtype=float))
        mass_ratio = tuple(float(m) for m in mus)
    s = _species(_system(system, "impurity_table", alpha=alpha, alpha12=alpha12, mass_ratio=mass_ratio,
                         size_ratio=size_ratio, model=model))
    if not s.tracers:
        raise ValueError("impurity_table: mass_ratio is required (or a system with tracer species)")
    imp = theory_at(a, system=s, rule=rule).impurity
    return _impurity_columns(imp, [t.mass_ratio for t in s.tracers])


def theory_table(a, *, system, rule="default"):
    """The columns of :func:`gas_table` and (a system with tracers) :func:`impurity_table` of
    ``system`` at ``a``, from one :func:`jaxcouette.theory_at` call."""
    from .theory import theory_at

    a = np.asarray(a, dtype=float)
    th = theory_at(a, system=_species(system), rule=rule)
    out = _gas_columns(a, th.gas)
    if th.impurity is not None:
        out.update(_impurity_columns(th.impurity, [t.mass_ratio for t in system.tracers]))
    return out


def write_table(columns, path, **settings):
    """Write the numpy ``columns`` (a dict of equal-length 1-D arrays) as CSV with a header, and a
    JSON sidecar (same stem) holding ``settings`` and :func:`jaxcouette.metadata.run_metadata`.
    Returns ``(csv_path, json_path)``."""
    import json
    import pathlib

    from .metadata import jsonable, run_metadata

    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = list(columns)
    data = np.column_stack([np.asarray(columns[k], dtype=float) for k in names])
    np.savetxt(path, data, delimiter=",", header=",".join(names), comments="", fmt="%.12g")
    meta = run_metadata(**settings)
    meta["columns"] = names
    side = path.with_suffix(".json")
    side.write_text(json.dumps(jsonable(meta), indent=2))
    return path, side

