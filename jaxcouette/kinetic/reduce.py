r"""Bulk reduction of the solver's profiles, exactly as the DSMC measurement does it
(docs/theory.md §9.3; :mod:`jaxcouette.dsmc.measure`), written in JAX so that it can be
differentiated.

On the cell centres y_i: ν2 = n2 T2^{1/2} (c = 1), s(y) = ∫ν2 dy by the trapezoid rule with s = 0 at
mid-channel (linear interpolation); bulk = the cells with |y| < ``bulk_fraction`` · L/2 (weighted by
the fraction of each cell inside the window, :func:`bulk_mask`: the DSMC's 0/1 mask when the window
ends on cell faces);
least-squares fits u_x = u0 + a s and T2 = c0 + c1 s + c2 s² over the bulk cells, γ = −c2 (m2 = 1);
η* = −⟨P_xy⟩/(⟨p⟩ a), N = ⟨P_xx − P_yy⟩/⟨p⟩, M = ⟨P_zz − P_yy⟩/⟨p⟩, P_yy/p = ⟨P_yy⟩/⟨p⟩ (bulk
means), κ* and φ* the slopes through the origin of −q_y and q_x against (5p/2)∂_sT2 over the bulk
cells with |s| > ``centre_exclusion`` · max|s|. Tracer: χ = ⟨T1⟩/⟨T2⟩, the same with p1 = n1 T1,
mass μ and ∂_sT2; the checks ``p_spread``, ``du_max``, ``n_ratio_spread``, ``chi_spread``; and
for the Couette class (:mod:`jaxcouette.couette_classes`) the slope ``T_slope`` = c1 = ∂_sT2 at
s = 0 and the wall positions ``s_lower``, ``s_upper`` (s extrapolated half a cell beyond the
outer cell centres).
"""
from __future__ import annotations

import jax.numpy as jnp

from .operators import spd_solve

__all__ = ["GAS_FIELDS", "IMPURITY_FIELDS", "cell_centres", "bulk_mask", "scaled_coordinate", "reduce_gas",
           "reduce_tracer"]

GAS_FIELDS = ("a", "gamma", "eta", "N", "M", "Pyy", "kappa", "phi")
IMPURITY_FIELDS = ("chi", "eta1", "N1", "M1", "Pyy1", "kappa1", "phi1")


def cell_centres(length, K):
    """Cell centres y_i = −L/2 + (i + ½) L/K."""
    return -0.5 * length + (jnp.arange(K) + 0.5) * (length / K)


def bulk_mask(K, bulk_fraction):
    """Weight of every cell in the bulk window |y| ≤ ``bulk_fraction`` · L/2: the fraction of the
    cell inside it (static). When the window edges fall on cell faces (K·bulk_fraction/2 an
    integer, e.g. the DSMC's 100 cells and the central half) these are the DSMC's 0/1 weights of
    the cells whose centre is inside; otherwise the edge cells count in part, so that the fits
    converge to the continuous fits over the window as the cells shrink."""
    import numpy as np

    y = -0.5 + (np.arange(K) + 0.5) / K
    return np.clip((0.5 * bulk_fraction - (np.abs(y) - 0.5 / K)) * K, 0.0, 1.0)


def scaled_coordinate(y, n, T):
    """s(y) = ∫ n T^{1/2} dy (trapezoid on the cell centres), s = 0 at y = 0 (linear interpolation;
    the centres are those of uniform cells, symmetric about 0)."""
    nu = n * jnp.sqrt(jnp.maximum(T, 0.0))
    s = jnp.concatenate([jnp.zeros(1), jnp.cumsum(0.5 * (nu[1:] + nu[:-1]) * jnp.diff(y))])
    K = y.shape[0]
    if K % 2:  # uniform cells: y = 0 is the centre of the middle cell, or the face between two
        s0 = s[K // 2]
    else:
        s0 = 0.5 * (s[K // 2 - 1] + s[K // 2])
    return s - s0


def _polyfit(x, y, w, deg):
    """Weighted least-squares polynomial coefficients (highest power first, as numpy.polyfit)."""
    scale = jnp.sqrt(jnp.sum(w * x * x) / jnp.sum(w))
    t = x / scale
    V = jnp.stack([t ** p for p in range(deg, -1, -1)], -1)
    A = (V * w[:, None]).T @ V
    b = (V * w[:, None]).T @ y
    c = spd_solve(A, b)
    return c / scale ** jnp.arange(deg, -1, -1)


def _through_origin(x, y, w):
    den = jnp.sum(w * x * x)
    return jnp.where(den > 0, jnp.sum(w * x * y) / jnp.where(den > 0, den, 1.0), jnp.nan)


def _spread(x, w):
    big = jnp.max(jnp.where(w > 0, x, -jnp.inf))
    small = jnp.min(jnp.where(w > 0, x, jnp.inf))
    return (big - small) / (jnp.sum(w * x) / jnp.sum(w))


def reduce_gas(mo, y, bulk, centre_exclusion):
    """Gas fields (dict) and the reduction's by-products (s, ∂_sT, weights) from the gas
    :class:`~.operators.Moments` ``mo`` on the cell centres ``y``; ``bulk`` a static mask."""
    w = jnp.asarray(bulk, dtype=y.dtype)
    s = scaled_coordinate(y, mo.n, mo.T)
    a = _polyfit(s, mo.ux, w, 1)[0]
    c2, c1, _ = _polyfit(s, mo.T, w, 2)
    p = mo.n * mo.T
    mean = lambda q: jnp.sum(w * q) / jnp.sum(w)  # noqa: E731
    pb = mean(p)
    dTds = c1 + 2.0 * c2 * s
    smax = jnp.max(jnp.where(w > 0, jnp.abs(s), 0.0))
    far = w * (jnp.abs(s) > centre_exclusion * smax)
    gq = 2.5 * p * dTds
    out = {"a": a, "gamma": -c2, "eta": -mean(mo.Pxy) / (pb * a), "N": mean(mo.Pxx - mo.Pyy) / pb,
           "M": mean(mo.Pzz - mo.Pyy) / pb, "Pyy": mean(mo.Pyy) / pb, "kappa": -_through_origin(gq, mo.qy, far),
           "phi": _through_origin(gq, mo.qx, far), "p_spread": _spread(p, w),
           "T_slope": c1, "s_lower": s[0] - 0.5 * (s[1] - s[0]), "s_upper": s[-1] + 0.5 * (s[-1] - s[-2])}
    return out, dict(s=s, dTds=dTds, w=w, far=far, a=a)


def reduce_tracer(mo1, mo2, aux, mass):
    """Tracer fields (dict) from its moments ``mo1``, the gas moments ``mo2`` and the gas
    reduction's by-products ``aux`` (:func:`reduce_gas`)."""
    w, far, a, dTds = aux["w"], aux["far"], aux["a"], aux["dTds"]
    mean = lambda q: jnp.sum(w * q) / jnp.sum(w)  # noqa: E731
    p1 = mo1.n * mo1.T
    p1b = mean(p1)
    gq1 = 2.5 * p1 / mass * dTds
    return {"chi": mean(mo1.T) / mean(mo2.T), "eta1": -mean(mo1.Pxy) / (p1b * a),
            "N1": mean(mo1.Pxx - mo1.Pyy) / p1b, "M1": mean(mo1.Pzz - mo1.Pyy) / p1b, "Pyy1": mean(mo1.Pyy) / p1b,
            "kappa1": -_through_origin(gq1, mo1.qy, far), "phi1": _through_origin(gq1, mo1.qx, far),
            "du_max": jnp.max(jnp.where(w > 0, jnp.abs(mo1.ux - mo2.ux), 0.0)),
            "n_ratio_spread": _spread(mo1.n / mo2.n, w), "chi_spread": _spread(mo1.T / mo2.T, w)}
