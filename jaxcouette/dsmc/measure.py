r"""Measurement of the bulk quantities from sampled DSMC profiles (THEORY.md §9.3).

From the time-averaged raw moments :math:`E_{i}, E_{ij}, E_{|v|^2 i}` of each cell (density
normalised to mean gas density 1, :math:`m_2 = 1`):

.. math::

    P_{ij} = m n (E_{ij} - u_iu_j),\qquad T = P_{kk}/(3n),\qquad
    q_i = \frac{mn}{2}\big[E_{|v|^2 i} - 2u_jE_{ij} - u_iE_{kk} + 2u_i|\mathbf u|^2\big].

Couette (:func:`measure`): :math:`\nu_2 = n_2T_2^{1/2}` (c = 1), :math:`s(y) = \int_0^y\nu_2\,dy'`
(trapezoid, s = 0 at mid-channel), bulk = the central ``bulk_fraction`` of the channel;
least-squares fits :math:`u_x = u_0 + a s`, :math:`T_2 = c_0 + c_1 s + c_2 s^2`,
:math:`\gamma = -c_2/m_2`;

.. math::

    \eta^* = -\frac{P_{xy}}{p a},\quad N = \frac{P_{xx}-P_{yy}}{p},\quad M = \frac{P_{zz}-P_{yy}}{p},
    \quad \kappa^* = -\frac{q_y}{(5p/2m_2)\,\partial_sT_2},\quad
    \phi^* = \frac{q_x}{(5p/2m_2)\,\partial_sT_2},

with bulk averages of the tensor components and the heat-flux coefficients fitted (through the
origin) of :math:`q` against :math:`(5p/2m)\partial_sT_2` over the bulk cells with
:math:`|s| >` ``centre_exclusion`` · max|s| (the centre, where :math:`\partial_sT\to 0`, carries no
signal). Impurity: :math:`\chi = T_1/T_2`, the same reductions with :math:`p_1 = n_1T_1`, :math:`m_1`
and :math:`\partial_sT_2`. Error bars: delete-one-block jackknife over the time blocks.

Lees–Edwards (:func:`measure`, dispatched): box-global moments relative to the imposed flow;
:math:`a = \dot\gamma/(n T^{1/2})` with the time-averaged T, and the same tensor reductions.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["cell_moments", "profiles", "measure", "jackknife"]

GAS_KEYS = ("a", "gamma", "eta", "N", "M", "Pyy", "kappa", "phi")
IMPURITY_KEYS = ("chi", "eta1", "N1", "M1", "Pyy1", "kappa1", "phi1")


def cell_moments(S, columns, *, samples, particles, length, mass=1.0):
    """Per-cell hydrodynamic fields from raw moment sums ``S`` (cells, columns).

    Returns a dict with y-independent arrays: n, u (C,3), T, P (C,3,3), q (C,3) (NaN where a
    moment was not sampled).
    """
    S = np.asarray(S, float)
    C = S.shape[0]
    col = {c: S[:, i] for i, c in enumerate(columns)}
    cnt = col["1"]
    dy = length / C
    n = cnt / samples * (length / particles) / dy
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


def _species_fields(result, species, sums, nblocks=None):
    """Fields from (blocks, C, k) sums, or from (C, k) sums covering ``nblocks`` blocks."""
    sc = result.scene
    if species == "gas":
        N, m = sc.gas.particles, 1.0
    else:
        N, m = sc.impurity.particles, float(sc.impurity.mass_ratio)
    if sums.ndim == 3:
        nblocks, S = sums.shape[0], sums.sum(0)
    else:
        S = sums
    return cell_moments(S, result.columns, samples=result.samples_per_block * nblocks,
                        particles=N, length=sc.boundary.length, mass=m)


def profiles(result, species="gas"):
    """Time-averaged cell profiles of one species, with the cell centres ``y`` and ``s(y)``."""
    f = _species_fields(result, species, result.sums[species])
    L = result.scene.boundary.length
    C = f["n"].shape[0]
    f["y"] = (np.arange(C) + 0.5) * (L / C) - L / 2
    g = _species_fields(result, "gas", result.sums["gas"]) if species != "gas" else f
    f["s"] = _scaled_coordinate(f["y"], g["n"], g["T"])
    return f


def _scaled_coordinate(y, n, T):
    nu = n * np.sqrt(np.maximum(T, 0.0))
    s = np.concatenate([[0.0], np.cumsum(0.5 * (nu[1:] + nu[:-1]) * np.diff(y))])
    s0 = np.interp(0.0, y, s)
    return s - s0


def _fit_coef(gvals, qvals):
    den = np.sum(gvals * gvals)
    return np.sum(gvals * qvals) / den if den > 0 else np.nan


def _estimate_couette(result, sums, nb, bulk_fraction, centre_exclusion):
    sc = result.scene
    L = sc.boundary.length
    g = _species_fields(result, "gas", sums["gas"], nb)
    C = g["n"].shape[0]
    y = (np.arange(C) + 0.5) * (L / C) - L / 2
    s = _scaled_coordinate(y, g["n"], g["T"])
    bulk = np.abs(y) < bulk_fraction * L / 2
    sb = s[bulk]
    ux = g["u"][bulk, 0]
    a = np.polyfit(sb, ux, 1)[0]
    c2, c1, c0 = np.polyfit(sb, g["T"][bulk], 2)
    out = {"a": a, "gamma": -c2}
    p = g["n"] * g["T"]
    pb = np.mean(p[bulk])
    P = g["P"][bulk]
    out["eta"] = -np.mean(P[:, 0, 1]) / (pb * a)
    out["N"] = np.mean(P[:, 0, 0] - P[:, 1, 1]) / pb
    out["M"] = np.mean(P[:, 2, 2] - P[:, 1, 1]) / pb
    out["Pyy"] = np.mean(P[:, 1, 1]) / pb
    dTds = c1 + 2 * c2 * s
    far = bulk & (np.abs(s) > centre_exclusion * np.max(np.abs(sb)))
    gq = 2.5 * p[far] * dTds[far]
    out["kappa"] = -_fit_coef(gq, g["q"][far, 1])
    out["phi"] = _fit_coef(gq, g["q"][far, 0])
    out["p_spread"] = (np.max(p[bulk]) - np.min(p[bulk])) / pb
    if "impurity" in sums:
        mu = float(sc.impurity.mass_ratio)
        f = _species_fields(result, "impurity", sums["impurity"], nb)
        p1 = f["n"] * f["T"]
        p1b = np.mean(p1[bulk])
        P1 = f["P"][bulk]
        out["chi"] = np.mean(f["T"][bulk]) / np.mean(g["T"][bulk])
        out["eta1"] = -np.mean(P1[:, 0, 1]) / (p1b * a)
        out["N1"] = np.mean(P1[:, 0, 0] - P1[:, 1, 1]) / p1b
        out["M1"] = np.mean(P1[:, 2, 2] - P1[:, 1, 1]) / p1b
        out["Pyy1"] = np.mean(P1[:, 1, 1]) / p1b
        gq1 = 2.5 * p1[far] / mu * dTds[far]
        out["kappa1"] = -_fit_coef(gq1, f["q"][far, 1])
        out["phi1"] = _fit_coef(gq1, f["q"][far, 0])
        out["du_max"] = np.max(np.abs(f["u"][bulk, 0] - g["u"][bulk, 0]))
        r = f["n"][bulk] / g["n"][bulk]
        out["n_ratio_spread"] = (np.max(r) - np.min(r)) / np.mean(r)
    return out


def _estimate_usf(result, sums, nb):
    sc = result.scene
    g = _species_fields(result, "gas", sums["gas"], nb)
    n, T, P = g["n"][0], g["T"][0], g["P"][0]
    p = n * T
    a = sc.boundary.shear_rate / (n * math.sqrt(T))
    out = {"a": a, "gamma": 0.0, "eta": -P[0, 1] / (p * a), "N": (P[0, 0] - P[1, 1]) / p,
           "M": (P[2, 2] - P[1, 1]) / p, "Pyy": P[1, 1] / p, "T": T}
    if "impurity" in sums:
        f = _species_fields(result, "impurity", sums["impurity"], nb)
        P1 = f["P"][0]
        p1 = f["n"][0] * f["T"][0]
        out.update({"chi": f["T"][0] / T, "eta1": -P1[0, 1] / (p1 * a), "N1": (P1[0, 0] - P1[1, 1]) / p1,
                    "M1": (P1[2, 2] - P1[1, 1]) / p1, "Pyy1": P1[1, 1] / p1})
    return out


def jackknife(estimator, sums: dict):
    """Delete-one-block jackknife of ``estimator(summed_sums, nblocks)``.

    ``sums``: species -> (blocks, C, k). Returns (estimate on all blocks, standard errors) dicts.
    """
    B = next(iter(sums.values())).shape[0]
    tot = {k: v.sum(0) for k, v in sums.items()}
    full = estimator(tot, B)
    if B < 2:
        return full, {k: np.nan for k in full}
    reps = []
    for b in range(B):
        reps.append(estimator({k: tot[k] - sums[k][b] for k in sums}, B - 1))
    err = {}
    for k in full:
        vals = np.array([r[k] for r in reps], float)
        err[k] = float(np.sqrt((B - 1) / B * np.sum((vals - vals.mean()) ** 2)))
    return full, err


def measure(result, *, bulk_fraction: float = 0.5, centre_exclusion: float = 0.2) -> dict:
    """Bulk values and jackknife standard errors (keys ``name`` and ``name_err``).

    Args:
        result: a :class:`~jaxcouette.dsmc.SimulationResult`.
        bulk_fraction: fraction of the channel (centred) used as the bulk (Couette only); the
            Knudsen layers outside it are excluded. 0.5 = central half (THEORY.md §9.3, §9.5).
        centre_exclusion: heat-flux fits use bulk cells with |s| > centre_exclusion · max|s|.

    Returns:
        dict with a, gamma, eta, N, M, Pyy, kappa, phi (gas) and, with an impurity, chi, eta1, N1,
        M1, Pyy1, kappa1, phi1, each with ``_err``; Couette runs also report the diagnostics
        p_spread (relative spread of p = n T in the bulk) and, with an impurity, du_max and
        n_ratio_spread (THEORY.md §9.3.4). Lees–Edwards runs have no heat flux; gamma = 0.
    """
    if not 0.0 < bulk_fraction <= 1.0:
        raise ValueError(f"bulk_fraction must lie in (0, 1], got {bulk_fraction!r}")
    if not 0.0 <= centre_exclusion < 1.0:
        raise ValueError(f"centre_exclusion must lie in [0, 1), got {centre_exclusion!r}")
    sums = {k: np.asarray(v, float) for k, v in result.sums.items()}
    need = {"1", "x", "y", "z", "xx", "yy", "zz", "xy"}
    if not need <= set(result.columns):
        raise ValueError("measure needs the scene to sample density, velocity, temperature and pressure")
    if result.scene.lees_edwards:
        est = lambda S, nb: _estimate_usf(result, S, nb)  # noqa: E731
    else:
        est = lambda S, nb: _estimate_couette(result, S, nb, bulk_fraction, centre_exclusion)  # noqa: E731
    with np.errstate(invalid="ignore", divide="ignore"):
        full, err = jackknife(est, sums)
    out = {}
    for k, v in full.items():
        out[k] = float(v)
        out[k + "_err"] = err[k]
    return out
