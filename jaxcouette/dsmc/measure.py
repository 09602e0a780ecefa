r"""Measurement of the bulk quantities from sampled DSMC profiles (docs/theory.md §9.3).

From the time-averaged raw moments :math:`E_{i}, E_{ij}, E_{|v|^2 i}` of each cell (density
normalised to the species' mean density, :math:`m_2 = 1`):

.. math::

    P_{ij} = m n (E_{ij} - u_iu_j),\qquad T = P_{kk}/(3n),\qquad
    q_i = \frac{mn}{2}\big[E_{|v|^2 i} - 2u_jE_{ij} - u_iE_{kk} + 2u_i|\mathbf u|^2\big].

Couette: :math:`\nu_2 = c\,n_2T_2^{1/2}` (BGK: c = 1; hard spheres: c = (1+α)Kσ2² of the scene's
preset, the only place the preset enters a hard-sphere result), :math:`s(y) = \int_0^y\nu_2\,dy'` (trapezoid, s = 0 at
mid-channel), bulk = the central ``bulk_fraction`` of the channel; least-squares fits
:math:`u_x = u_0 + a s`, :math:`T_2 = c_0 + c_1 s + c_2 s^2`, :math:`\gamma = -c_2/m_2`;

.. math::

    \eta^* = -\frac{P_{xy}}{p a},\quad N = \frac{P_{xx}-P_{yy}}{p},\quad M = \frac{P_{zz}-P_{yy}}{p},
    \quad \kappa^* = -\frac{q_y}{(5p/2m_2)\,\partial_sT_2},\quad
    \phi^* = \frac{q_x}{(5p/2m_2)\,\partial_sT_2},

with bulk averages of the tensor components and the heat-flux coefficients fitted (through the
origin) of :math:`q` against :math:`(5p/2m)\partial_sT_2` over the bulk cells with
:math:`|s| >` ``centre_exclusion`` · max|s| (the centre, where :math:`\partial_sT\to 0`, carries no
signal). Impurity j: :math:`\chi = \bar T_1/\bar T_2` (bulk means), the same reductions with
:math:`p_1 = n_1T_1`, :math:`m_1` and :math:`\partial_sT_2`. Lees–Edwards: box-global moments
relative to the imposed flow; :math:`a = \dot\gamma/(n T^{1/2})`, γ = 0, no heat flux.

Error bars and covariances (:mod:`jaxcouette.dsmc.errors`): the delete-one-block replicates over
the run's (fine) time blocks give each estimate's pseudo-values (the delta-method linearisation);
the error of the mean of that series is read with its autocorrelation (Γ-method, automatic
window), so correlated blocks count as what they are worth: ``<name>_neff`` = N_blocks/(2τ_int)
effective independent samples. Members of an ensemble with identical parameters also give the
assumption-free scatter error ``<name>_ens_err``. The result is a :class:`Measurement` pytree whose
field names are those of :class:`jaxcouette.GasSolution` / :class:`jaxcouette.ImpuritySolution`,
each with ``<name>_err``.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import jax
import numpy as np

from .._validate import scalar
from . import errors as _errors
from .histograms import reduce_histograms

__all__ = ["GAS_FIELDS", "IMPURITY_FIELDS", "Measurement", "RunInfo", "Jackknife", "TheoryComparison",
           "cell_moments", "profiles", "measure", "jackknife", "compare_with_theory"]

GAS_FIELDS = ("a", "gamma", "eta", "N", "M", "Pyy", "kappa", "phi")
IMPURITY_FIELDS = ("chi", "eta1", "N1", "M1", "Pyy1", "kappa1", "phi1")
_COVARIANCES = ("cov_a_gamma", "cov_a_chi", "cov_gamma_chi")
_GAS_CHECKS = ("p_spread",)
_IMPURITY_CHECKS = ("du_max", "n_ratio_spread", "chi_spread")


class RunInfo(NamedTuple):
    """How the measured run was made and reduced (static part of a :class:`Measurement`)."""

    steps: int
    transient: int
    blocks: int
    samples_per_block: int
    bulk_fraction: float
    centre_exclusion: float
    wall_time: float
    updates_per_s: float


#: the fields of a Measurement, all generated from GAS_FIELDS + IMPURITY_FIELDS and the suffixes:
#: each measured value with its error, the covariances and checks (in this order, then the pytree's
#: replicates and params), then per measured value the effective samples and the ensemble error
_MEASURED = GAS_FIELDS + IMPURITY_FIELDS
_SUFFIXES_REQUIRED = ("", "_err")
_SUFFIXES_ERROR_INFO = ("_neff", "_ens_err")
_VALUE_FIELDS = (tuple(k + s for k in _MEASURED for s in _SUFFIXES_REQUIRED)
                 + _COVARIANCES + _GAS_CHECKS + _IMPURITY_CHECKS)
_ERROR_INFO = tuple(k + s for s in _SUFFIXES_ERROR_INFO for k in _MEASURED)
_VALUES = _VALUE_FIELDS + _ERROR_INFO
_DATA = _VALUE_FIELDS + ("replicates", "params") + _ERROR_INFO
#: fields with a trailing species axis (one value per impurity species; none for a scalar tracer)
_SPECIES_VALUES = (tuple(k + s for k in IMPURITY_FIELDS for s in _SUFFIXES_REQUIRED + _SUFFIXES_ERROR_INFO)
                   + ("cov_a_chi", "cov_gamma_chi") + _IMPURITY_CHECKS)


def _generated_fields(cls):
    """A frozen dataclass of ``cls`` (methods only) with the fields generated from the one list:
    required ``_VALUE_FIELDS + (replicates, params)``, then, defaulting to None, ``scene``, ``run``,
    ``_ERROR_INFO`` and ``velocity_histograms``."""
    required = _VALUE_FIELDS + ("replicates", "params")
    optional = ("scene", "run") + _ERROR_INFO + ("velocity_histograms",)
    cls.__annotations__ = {name: Any for name in required + optional}
    for name in optional:
        setattr(cls, name, None)
    return dataclasses.dataclass(frozen=True)(cls)


@_generated_fields
class Measurement:
    r"""Bulk values of a DSMC run with their errors (a pytree; one entry per ensemble member).

    Gas fields (ensemble shape): ``a, gamma, eta, N, M, Pyy, kappa, phi`` (:data:`GAS_FIELDS`);
    impurity fields (ensemble shape + ``(n_impurities,)``): ``chi, eta1, N1, M1, Pyy1, kappa1,
    phi1`` (:data:`IMPURITY_FIELDS`); each with ``<name>_err`` (correlation-aware error,
    :mod:`~jaxcouette.dsmc.errors`), ``<name>_neff`` (effective independent samples behind it;
    < 20 means the run is too short to estimate its own error, and :func:`measure` warns) and
    ``<name>_ens_err`` (the scatter of the ensemble members with identical parameters: the error
    of one member, NaN without such replicates) — the fields are generated from those two lists.
    Covariances from the same analysis (what a fit with errors in a needs):
    ``cov_a_gamma``, ``cov_a_chi``, ``cov_gamma_chi``. Checks (docs/theory.md §9.3.4): ``p_spread``
    (relative spread of p = nT over the bulk cells), ``du_max`` = max|u1 − u2|,
    ``n_ratio_spread`` and ``chi_spread`` (relative spreads of n1/n2 and T1/T2 over the bulk).
    ``replicates``: the delete-one-block estimates of every field (block axis after the ensemble
    axes), for any other covariance (:meth:`covariance`) or derived quantity (its pseudo-values,
    :func:`~jaxcouette.dsmc.errors.pseudo_values`). ``params``: the run's
    :class:`~.params.Params`; static: ``scene`` and ``run`` (:class:`RunInfo`).
    ``velocity_histograms`` (opt-in, :func:`~jaxcouette.dsmc.histograms.reduce_histograms`):
    ``[species][component]`` = ``(edges, density, density_err)``, ``[species]["xy"]`` =
    ``(edges_x, edges_y, density, density_err)``; None unless the scene sampled them.
    Lees–Edwards runs have γ = 0 (error 0) and NaN heat-flux fields. Immutable (frozen).
    """

    @property
    def ensemble_shape(self) -> tuple:
        return tuple(np.shape(self.a))

    @property
    def systems(self) -> tuple:
        """The :class:`~jaxcouette.system.System` of every member (1-tuple for a single run)."""
        from .params import systems_of

        return systems_of(self.scene, self.params)

    @property
    def system(self):
        """The physical system measured (α, model, tracer species with μ, ω, α12); ValueError
        naming what differs when the ensemble members are different systems (see :attr:`systems`)."""
        from .params import common_system

        return common_system(self.systems)

    def covariance(self, x, y):
        """Covariance of fields ``x`` and ``y`` from the block replicates, by the analysis of the
        errors: for a, γ, χ the joint positive-definite matrix the ``cov_*`` fields come from
        (:func:`~jaxcouette.dsmc.errors.covariance_matrix`), for any other pair the pairwise
        :func:`~jaxcouette.dsmc.errors.covariance` of their pseudo-values."""
        lead = len(self.ensemble_shape)
        if {x, y} <= set(_FIT_FIELDS):
            z = {k: _pseudo(getattr(self, k), self.replicates[k], lead) for k in _FIT_FIELDS}
            if not lead:
                out = np.asarray(_fit_covariance(z)[(x, y)])
            else:
                E = np.shape(self.a)
                out = [_fit_covariance({k: v[i] for k, v in z.items()})[(x, y)] for i in np.ndindex(*E)]
                out = np.asarray(out).reshape(E + np.shape(out[0]))
            scalar_tracer = self.scene is not None and self.scene.scalar_tracer
            # one tracer declared as a number: no species axis (numpy rule, as the cov_* fields)
            return out[..., 0] if scalar_tracer and "chi" in (x, y) and out.ndim > lead else out
        zx = _pseudo(getattr(self, x), self.replicates[x], lead)
        zy = _pseudo(getattr(self, y), self.replicates[y], lead)
        return _series_covariance(zx, zy, lead)

    def member(self, i) -> "Measurement":
        """Member ``i`` of an ensemble measurement."""
        if not self.ensemble_shape:
            raise ValueError("member() needs an ensemble measurement")
        return jax.tree_util.tree_map(lambda x: np.asarray(x)[i], self)

    def rows(self) -> list:
        """Flat rows (one per member) for CSV/JSON: every field, impurity fields suffixed by the
        species index when there is more than one impurity species, plus the parameters (with
        the relative ``wall_speed`` and the mean ``wall_temperature`` beside the per-wall values)."""
        ms = [self.member(i) for i in range(self.ensemble_shape[0])] if self.ensemble_shape else [self]
        out = []
        for m in ms:
            T = np.shape(m.chi)[-1] if np.ndim(m.chi) else 1
            r = {}
            for k in _VALUES:
                v = np.asarray(getattr(m, k), dtype=float)
                if v.ndim == 0:
                    r[k] = float(v)
                else:
                    for j in range(T):
                        r[k if T == 1 else f"{k}_{j}"] = float(v[j])
            pd = m.params._asdict()
            pd = dict(list(pd.items())[:3] + [("wall_speed", m.params.wall_speed),
                                              ("wall_temperature", m.params.wall_temperature)] + list(pd.items())[3:])
            for k, v in pd.items():
                v = np.asarray(v, dtype=float)
                if v.ndim == 0:
                    r[k] = float(v)
                else:
                    for j in range(T):
                        r[k if T == 1 else f"{k}_{j}"] = float(v[j])
            out.append(r)
        return out

    def to_dict(self) -> dict:
        """JSON-able: the fields (lists), the parameters, the scene and the run info."""
        d = {k: np.asarray(getattr(self, k)).tolist() for k in _VALUES}
        d["params"] = self.params.to_dict()
        d["scene"] = None if self.scene is None else self.scene.to_dict()
        d["run"] = None if self.run is None else self.run._asdict()
        return d


jax.tree_util.register_dataclass(Measurement, data_fields=list(_DATA) + ["velocity_histograms"],
                                 meta_fields=["scene", "run"])


class Jackknife(NamedTuple):
    """Block analysis of an estimator (see :func:`jackknife`): per key the ``value`` (all blocks),
    its correlation-aware ``error``, the delete-one-block ``replicates`` (B, ...), the effective
    samples ``neff`` and the ``too_short`` flags (:mod:`~jaxcouette.dsmc.errors`)."""

    value: dict
    error: dict
    replicates: dict
    neff: dict = None
    too_short: dict = None

    def covariance(self, x, y):
        """Covariance of two estimates from their pseudo-values (same analysis as the errors)."""
        return _series_covariance(_pseudo(self.value[x], self.replicates[x], 0),
                                  _pseudo(self.value[y], self.replicates[y], 0), 0)


def _pseudo(full, replicates, axis):
    """Pseudo-values of ``replicates`` (block axis ``axis``) around ``full``."""
    return _errors.pseudo_values(full, replicates, axis=axis)


def _series_covariance(zx, zy, axis):
    """Covariance of the means of two pseudo-value series (block ``axis``; leading axes before it
    are ensemble members, analysed one by one). NaN for fewer than 2 blocks."""
    zx, zy = np.moveaxis(np.asarray(zx, float), axis, 0), np.moveaxis(np.asarray(zy, float), axis, 0)
    if zx.shape[0] < 2:
        nd = max(zx.ndim, zy.ndim)
        return np.full(np.broadcast_shapes(zx.shape + (1,) * (nd - zx.ndim),
                                           zy.shape + (1,) * (nd - zy.ndim))[1:], np.nan)
    if axis == 0:
        return _errors.covariance(zx, zy)
    # (B, E..., rest): the members are independent series: one covariance per member
    E = zx.shape[1:axis + 1]
    out = [_errors.covariance(zx[(slice(None),) + i], zy[(slice(None),) + i]) for i in np.ndindex(*E)]
    return np.asarray(out).reshape(E + np.shape(out[0]))


_FIT_FIELDS = ("a", "gamma", "chi")


def _fit_covariance(z):
    """Joint covariance of (a, γ, χ_0..χ_{T-1}) of one run from their pseudo-value series
    ``z[name]`` (B,) / (B, T): one positive-definite matrix (errors.covariance_matrix), returned
    as a dict (x, y) -> value (χ entries per species)."""
    za, zg, zc = z["a"], z["gamma"], np.asarray(z["chi"]).reshape(len(z["a"]), -1)
    T = zc.shape[1]
    if za.shape[0] < 2:
        C = np.full((2 + T, 2 + T), np.nan)
    else:
        C, _ = _errors.covariance_matrix(np.column_stack([za, zg, zc]))
    idx = {"a": 0, "gamma": 1}
    out = {}
    for x in _FIT_FIELDS:
        for y in _FIT_FIELDS:
            if x == "chi" and y == "chi":
                out[(x, y)] = np.diag(C)[2:].copy()
            elif x == "chi" or y == "chi":
                o = idx[y if x == "chi" else x]
                out[(x, y)] = C[o, 2:].copy()
            else:
                out[(x, y)] = C[idx[x], idx[y]]
    return out


def _analyse(full, reps):
    """(error, neff, too_short) per key of (full, delete-one replicates) dicts."""
    err, neff, short = {}, {}, {}
    for k, v in full.items():
        if reps[k].shape[0] < 2:
            err[k] = neff[k] = np.full(np.shape(v), np.nan)
            short[k] = np.ones(np.shape(v), dtype=bool)
            continue
        se = _errors.autocorrelation_error(_pseudo(v, reps[k], 0))
        err[k], neff[k], short[k] = se.error, se.neff, se.too_short
    return err, neff, short


def jackknife(estimator, sums: dict) -> Jackknife:
    """Block analysis of ``estimator(summed_sums, nblocks) -> dict``: the delete-one-block
    replicates over the time blocks, their pseudo-values (the delta-method linearisation) and the
    correlation-aware error of their mean (:func:`jaxcouette.dsmc.errors.autocorrelation_error`;
    for independent blocks it is the classic delete-one-block jackknife error).

    ``sums``: species -> (blocks, C, k). Values may be scalars or arrays (handled elementwise)."""
    full, rep = _errors.delete_one_replicates(estimator, sums)
    err, neff, short = _analyse(full, rep)
    return Jackknife(full, err, rep, neff, short)


def cell_moments(S, columns, *, samples, particles, mass=1.0):
    """Per-cell hydrodynamic fields from raw moment sums ``S`` (cells, columns).

    Returns a dict with arrays: n (relative to the mean density of the species), u (C,3), T,
    P (C,3,3), q (C,3) (NaN where a moment was not sampled).
    """
    S = np.asarray(S, float)
    C = S.shape[0]
    col = {c: S[:, i] for i, c in enumerate(columns)}
    cnt = col["1"]
    n = cnt / samples * C / particles
    w = np.where(cnt > 0, cnt, np.nan)
    nan = np.full(C, np.nan)
    u = np.stack([col.get(c, nan) / w for c in "xyz"], 1)
    E = np.full((C, 3, 3), np.nan)
    for i, a in enumerate("xyz"):
        for j, b in enumerate("xyz"):
            key = a + b if a + b in col else b + a
            if key in col:
                E[:, i, j] = col[key] / w
    P = mass * n[:, None, None] * (E - u[:, :, None] * u[:, None, :])
    T = np.trace(P, axis1=1, axis2=2) / (3 * n) if "xx" in col else nan
    q = np.full((C, 3), np.nan)
    if "v2x" in col:
        E3 = np.stack([col["v2" + c] / w for c in "xyz"], 1)
        Ekk = np.trace(E, axis1=1, axis2=2)
        uu = np.sum(u * u, 1)
        q = 0.5 * mass * n[:, None] * (E3 - 2 * np.einsum("cj,cij->ci", u, E) - u * Ekk[:, None]
                                       + 2 * u * uu[:, None])
    return {"n": n, "u": u, "T": T, "P": P, "q": q}


def _fields(result, s, S, nblocks):
    """Fields of species index ``s`` from (C, k) sums covering ``nblocks`` blocks."""
    sc = result.scene
    m = 1.0 if s == 0 else float(np.asarray(result.params.mass_ratio)[s - 1])
    return cell_moments(S, result.columns, samples=result.samples_per_block * nblocks,
                        particles=sc.species_particles[s], mass=m)


def _nu_coefficient(result):
    """ν2/(n2 T2^{1/2}) of the run's operator in the scene's preset (1 for BGK; hard spheres: the
    preset's law with the particles' diameter, docs/theory.md §2) — the only place the preset enters a
    hard-sphere result."""
    return float(np.asarray(result.scene.operator.nu_coefficient(result.scene, result.params)))


def _scaled_coordinate(y, n, T, c=1.0):
    nu = c * n * np.sqrt(np.maximum(T, 0.0))
    s = np.concatenate([[0.0], np.cumsum(0.5 * (nu[1:] + nu[:-1]) * np.diff(y))])
    return s - np.interp(0.0, y, s)


def _cell_centres(result):
    L = float(result.params.length)
    C = result.scene.ncells
    return (np.arange(C) + 0.5) * (L / C) - L / 2


def profiles(result, species="gas", *, member=None):
    """Time-averaged cell profiles of one species (name or index) of a single run (or of ensemble
    member ``member``), with the cell centres ``y`` and the scaled coordinate ``s(y)``."""
    if result.ensemble_shape:
        if member is None:
            raise ValueError("profiles of an ensemble result need member=<index>")
        result = result.member(member, state=False)
    s = result.scene.species_index(species)
    name = result.scene.species[s]
    nb = result.sums[name].shape[0]
    f = _fields(result, s, result.sums[name].sum(0), nb)
    f["y"] = _cell_centres(result)
    g = _fields(result, 0, result.sums["gas"].sum(0), nb) if s else f
    f["s"] = _scaled_coordinate(f["y"], g["n"], g["T"], _nu_coefficient(result))
    return f


def _fit_coef(gvals, qvals):
    den = np.sum(gvals * gvals)
    return np.sum(gvals * qvals) / den if den > 0 else np.nan


def _spread(x):
    return (np.max(x) - np.min(x)) / np.mean(x)


def _estimate_couette(result, sums, nb, bulk_fraction, centre_exclusion):
    sc = result.scene
    L = float(result.params.length)
    g = _fields(result, 0, sums["gas"], nb)
    y = _cell_centres(result)
    s = _scaled_coordinate(y, g["n"], g["T"], _nu_coefficient(result))
    bulk = np.abs(y) < bulk_fraction * L / 2
    sb = s[bulk]
    a = np.polyfit(sb, g["u"][bulk, 0], 1)[0]
    c2, c1, _ = np.polyfit(sb, g["T"][bulk], 2)
    p = g["n"] * g["T"]
    pb = np.mean(p[bulk])
    P = g["P"][bulk]
    dTds = c1 + 2 * c2 * s
    far = bulk & (np.abs(s) > centre_exclusion * np.max(np.abs(sb)))
    gq = 2.5 * p[far] * dTds[far]
    out = {"a": a, "gamma": -c2, "eta": -np.mean(P[:, 0, 1]) / (pb * a),
           "N": np.mean(P[:, 0, 0] - P[:, 1, 1]) / pb, "M": np.mean(P[:, 2, 2] - P[:, 1, 1]) / pb,
           "Pyy": np.mean(P[:, 1, 1]) / pb, "kappa": -_fit_coef(gq, g["q"][far, 1]),
           "phi": _fit_coef(gq, g["q"][far, 0]), "p_spread": _spread(p[bulk])}
    imp = {k: [] for k in IMPURITY_FIELDS + _IMPURITY_CHECKS}
    for j in range(sc.n_impurities):
        mu = float(np.asarray(result.params.mass_ratio)[j])
        f = _fields(result, j + 1, sums[sc.species[j + 1]], nb)
        p1 = f["n"] * f["T"]
        p1b = np.mean(p1[bulk])
        P1 = f["P"][bulk]
        gq1 = 2.5 * p1[far] / mu * dTds[far]
        imp["chi"].append(np.mean(f["T"][bulk]) / np.mean(g["T"][bulk]))
        imp["eta1"].append(-np.mean(P1[:, 0, 1]) / (p1b * a))
        imp["N1"].append(np.mean(P1[:, 0, 0] - P1[:, 1, 1]) / p1b)
        imp["M1"].append(np.mean(P1[:, 2, 2] - P1[:, 1, 1]) / p1b)
        imp["Pyy1"].append(np.mean(P1[:, 1, 1]) / p1b)
        imp["kappa1"].append(-_fit_coef(gq1, f["q"][far, 1]))
        imp["phi1"].append(_fit_coef(gq1, f["q"][far, 0]))
        imp["du_max"].append(np.max(np.abs(f["u"][bulk, 0] - g["u"][bulk, 0])))
        imp["n_ratio_spread"].append(_spread(f["n"][bulk] / g["n"][bulk]))
        imp["chi_spread"].append(_spread(f["T"][bulk] / g["T"][bulk]))
    out.update({k: np.asarray(v, dtype=float) for k, v in imp.items()})
    return out


def _estimate_usf(result, sums, nb):
    sc = result.scene
    g = _fields(result, 0, sums["gas"], nb)
    n, T, P = g["n"][0], g["T"][0], g["P"][0]
    p = n * T
    a = float(result.params.shear_rate) / (_nu_coefficient(result) * n * math.sqrt(T))
    out = {"a": a, "gamma": 0.0, "eta": -P[0, 1] / (p * a), "N": (P[0, 0] - P[1, 1]) / p,
           "M": (P[2, 2] - P[1, 1]) / p, "Pyy": P[1, 1] / p, "kappa": np.nan, "phi": np.nan,
           "p_spread": 0.0}
    imp = {k: [] for k in IMPURITY_FIELDS + _IMPURITY_CHECKS}
    for j in range(sc.n_impurities):
        f = _fields(result, j + 1, sums[sc.species[j + 1]], nb)
        P1 = f["P"][0]
        p1 = f["n"][0] * f["T"][0]
        for k, v in (("chi", f["T"][0] / T), ("eta1", -P1[0, 1] / (p1 * a)),
                     ("N1", (P1[0, 0] - P1[1, 1]) / p1), ("M1", (P1[2, 2] - P1[1, 1]) / p1),
                     ("Pyy1", P1[1, 1] / p1), ("kappa1", np.nan), ("phi1", np.nan),
                     ("du_max", abs(f["u"][0, 0] - g["u"][0, 0])), ("n_ratio_spread", 0.0),
                     ("chi_spread", 0.0)):
            imp[k].append(v)
    out.update({k: np.asarray(v, dtype=float) for k, v in imp.items()})
    return out


def _measure_one(result, bulk_fraction, centre_exclusion):
    sums = {k: np.asarray(v, float) for k, v in result.sums.items()}
    if result.scene.lees_edwards:
        est = lambda S, nb: _estimate_usf(result, S, nb)  # noqa: E731
    else:
        est = lambda S, nb: _estimate_couette(result, S, nb, bulk_fraction, centre_exclusion)  # noqa: E731
    with np.errstate(invalid="ignore", divide="ignore"):
        jk = jackknife(est, sums)
        out = {}
        for k in GAS_FIELDS + IMPURITY_FIELDS:
            out[k] = jk.value[k]
            out[k + "_err"] = jk.error[k]
            out[k + "_neff"] = jk.neff[k]
        # the covariances a fit reads: one joint positive-definite matrix of (a, γ, χ...)
        C = _fit_covariance({k: _pseudo(jk.value[k], jk.replicates[k], 0) for k in _FIT_FIELDS})
        out["cov_a_gamma"], out["cov_a_chi"], out["cov_gamma_chi"] = (
            C[("a", "gamma")], C[("a", "chi")], C[("gamma", "chi")])
    for k in _GAS_CHECKS + _IMPURITY_CHECKS:
        out[k] = jk.value[k]
    out["replicates"] = {k: jk.replicates[k] for k in GAS_FIELDS + IMPURITY_FIELDS}
    out["too_short"] = {k: np.asarray(jk.too_short[k]) & np.isfinite(jk.value[k])
                        for k in GAS_FIELDS + IMPURITY_FIELDS}
    return out


def _replicate_groups(params):
    """Group label per ensemble member: members with identical parameters share a label."""
    E = params.ensemble_shape[0]
    keys = [tuple(np.asarray(v).tobytes() for v in params.member(i)) for i in range(E)]
    labels = {k: i for i, k in reversed(list(enumerate(keys)))}
    return np.asarray([labels[k] for k in keys])


def measure(result, *, bulk_fraction: float = 0.5, centre_exclusion: float = 0.2) -> Measurement:
    """Bulk values, errors and covariances of a run or of every ensemble member.

    Errors: the correlation-aware analysis of the block pseudo-values
    (:mod:`jaxcouette.dsmc.errors`); it needs many blocks (>= 32; ``simulate`` defaults to 64) and
    a run long compared with its correlation times — a :class:`~jaxcouette.dsmc.errors.ShortRunWarning`
    names the fields with fewer than 20 effective samples. Ensemble members with identical
    parameters also give ``<name>_ens_err`` (their scatter).

    Args:
        result: a :class:`~jaxcouette.dsmc.SimulationResult`.
        bulk_fraction: centred fraction of the channel used as the bulk (Couette); the Knudsen
            layers outside it are excluded. 0.5 = central half (docs/theory.md §9.3, §9.5).
        centre_exclusion: heat-flux fits use bulk cells with |s| > centre_exclusion · max|s|.

    Returns:
        :class:`Measurement` (fields with the ensemble shape of the run).
    """
    scalar("bulk_fraction", bulk_fraction, 0.0, 1.0, lo_open=True)
    scalar("centre_exclusion", centre_exclusion, 0.0, 1.0, hi_open=True)
    need = {"1", "x", "y", "z", "xx", "yy", "zz", "xy"}
    if not need <= set(result.columns):
        raise ValueError("measure needs the scene to sample density, velocity, temperature and pressure")
    rows = [_measure_one(r, bulk_fraction, centre_exclusion) for r in result.members(state=False)]
    stack = (lambda xs: np.stack(xs)) if result.ensemble_shape else (lambda xs: xs[0])  # noqa: E731
    for k in GAS_FIELDS + IMPURITY_FIELDS:  # the ensemble (replicate) error, beside the run's own
        for r in rows:
            r[k + "_ens_err"] = np.full(np.shape(r[k]), np.nan)
        if result.ensemble_shape:
            ens = _errors.ensemble_error(np.stack([r[k] for r in rows]), _replicate_groups(result.params))
            for r, e in zip(rows, ens):
                r[k + "_ens_err"] = e
    vals = {k: np.asarray(stack([r[k] for r in rows]), dtype=float) for k in _VALUES}
    names = GAS_FIELDS + IMPURITY_FIELDS
    _errors.warn_if_too_short({k: np.stack([r["too_short"][k] for r in rows]) for k in names},
                              {k: vals[k + "_neff"] for k in names},
                              what=f"DSMC run ({result.blocks} blocks)")
    vals["replicates"] = {k: np.asarray(stack([r["replicates"][k] for r in rows]), dtype=float)
                          for k in GAS_FIELDS + IMPURITY_FIELDS}
    if result.scene.scalar_tracer:  # one tracer declared as a number: scalar impurity fields (numpy rule)
        for k in _SPECIES_VALUES:
            vals[k] = vals[k][..., 0]
        for k in IMPURITY_FIELDS:
            vals["replicates"][k] = vals["replicates"][k][..., 0]
    run = RunInfo(result.steps, result.transient, result.blocks, result.samples_per_block,
                  float(bulk_fraction), float(centre_exclusion), float(result.wall_time),
                  float(result.particle_updates / max(result.wall_time, 1e-12)))
    hist = None
    if getattr(result, "histograms", None) is not None:
        hist = reduce_histograms(result.scene, result.histograms, result.ensemble_shape)
    return Measurement(**vals, params=result.params, scene=result.scene, run=run, velocity_histograms=hist)


class TheoryComparison(NamedTuple):
    """DSMC vs theory at the measured a (see :func:`compare_with_theory`): dicts keyed by field
    name of the measured values, the theory values and the error of the difference (the analysis
    of :mod:`~jaxcouette.dsmc.errors` on its block pseudo-values)."""

    measured: dict
    theory: dict
    difference_err: dict

    @property
    def difference(self) -> dict:
        return {k: self.measured[k] - self.theory[k] for k in self.theory}


def compare_with_theory(m: Measurement, *, rule="default") -> TheoryComparison:
    """The theory at the measured shear rate of each member (docs/theory.md §9.3.6), and the error of
    DSMC − theory.

    The theory (:func:`jaxcouette.theory_at` at the run's :attr:`Measurement.systems`: α, model,
    and per tracer species α12, μ, ω) is evaluated at the measured a *and at every jackknife
    replicate's a*, so ``difference_err`` is the correlation-aware error of θ − θ_th(a) from the
    pseudo-values of the replicates θ_b − θ_th(a_b): it contains the uncertainty of a and its
    correlation with θ. Points below the critical a_c of the theory are NaN."""
    from ..theory import theory_at

    lead = len(m.ensemble_shape)
    reps = m.replicates
    a_all = np.concatenate([np.asarray(m.a)[..., None], np.moveaxis(reps["a"], lead, -1)], axis=-1)
    th = theory_at(a_all, system=m.systems if lead else m.system, rule=rule).fields()
    keys = GAS_FIELDS[1:] + (IMPURITY_FIELDS if m.scene.n_impurities else ())
    species = bool(m.scene.n_impurities) and not m.scene.scalar_tracer
    measured, theory, err = {}, {}, {}
    for k in keys:
        v = np.asarray(th[k], dtype=float)
        if k in IMPURITY_FIELDS and species:  # (..., B+1, T): replicate axis before the species axis
            full, rep = v[..., 0, :], np.moveaxis(v[..., 1:, :], -2, lead)
        else:
            full, rep = v[..., 0], np.moveaxis(v[..., 1:], -1, lead)
        resid = np.asarray(reps[k]) - rep
        measured[k], theory[k] = np.asarray(getattr(m, k), dtype=float), full
        z = _pseudo(measured[k] - full, resid, lead)
        err[k] = np.sqrt(_series_covariance(z, z, lead))
    return TheoryComparison(measured, theory, err)
