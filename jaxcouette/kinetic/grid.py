r"""Velocity and cell grids of the kinetic solver (docs/kinetic.md §2).

The Chu-reduced distributions g(y, v_x, v_y), h(y, v_x, v_y) live on a tensor grid:

* **v_x**: uniform nodes on [u_lo − c σ_hi, u_hi + c σ_hi] (c = ``cutoff`` thermal speeds beyond the
  range of flow velocities), weights Δv_x (the trapezoid rule for integrands that vanish at the
  ends: spectrally accurate for the smooth, rapidly decaying distributions in v_x);
* **v_y**: symmetric about 0 with **no node at v_y = 0** (the face v_y = 0 separates the half-ranges
  that the diffuse walls make discontinuous there), half-range nodes v_k = V φ(ξ_k), ξ_k = (k + ½)/N_h,
  V = c σ_hi, φ(ξ) = sinh(bξ)/sinh(b): clustered near v_y = 0, the spacing growing by cosh(b) to the
  edge, with b chosen from the temperature range so that the spacing at v_y = 0 resolves the coldest
  Maxwellian (σ_lo) as well as the edge resolves the hottest (σ_hi); weights V φ'(ξ_k)/N_h (the
  midpoint rule in ξ: spectral for full-range smooth integrands, since φ is odd).

σ = (T/m)^{1/2} for the species' mass m; T_lo, T_hi, u_lo, u_hi are the design ranges of the
temperature and flow velocity across the channel. All node arrays are JAX arrays (data, not static),
so grids of equal size but different ranges batch under ``vmap``.

Finite-volume coefficients of the drag ∂_v(V g) on a nonuniform 1-d grid (nodes v_j, weights w_j,
spacings d_{j±1/2}): the face flux is :math:`F_{j+1/2} d_{j+1/2} = B_j V_j g_j + A_{j+1} V_{j+1}
g_{j+1}` with :math:`A_j = w_j d_{j+1/2}/(d_{j-1/2}+d_{j+1/2})`, :math:`B_j = w_j
d_{j-1/2}/(d_{j-1/2}+d_{j+1/2})` — on a uniform grid the mean of the nodal V·g. These are the unique
two-point weights for which the discrete operator conserves mass and momentum and removes exactly
the energy ζ Σ w V² g of the continuous drag (taking V at the face instead over-cools by
ζ n Δv²/4 per component).
"""
from __future__ import annotations

import math
from typing import NamedTuple

import jax.numpy as jnp

__all__ = ["VelocityGrid", "velocity_grid", "fv_coefficients", "cluster_parameter"]


class FV(NamedTuple):
    """Two-point drag-flux weights of a 1-d grid: A (n,), B (n,), inverse spacings of the faces
    right of each node (n,; 0 at the last node) and left (n,; 0 at the first), inverse weights."""

    A: jnp.ndarray
    B: jnp.ndarray
    inv_dr: jnp.ndarray
    inv_dl: jnp.ndarray
    inv_w: jnp.ndarray


class VelocityGrid(NamedTuple):
    """Tensor velocity grid of one species (see the module docstring).

    Attributes:
        vx, wx: v_x nodes and weights (Nx,).
        vy, wy: positive half-range v_y nodes (ascending) and weights (Nh,); the full grid is
            (−vy[::-1], vy).
        fx, fy: :class:`FV` drag coefficients in v_x and in |v_y| (the v_y = 0 face carries no drag
            flux: V_y = v_y vanishes there).
    """

    vx: jnp.ndarray
    wx: jnp.ndarray
    vy: jnp.ndarray
    wy: jnp.ndarray
    fx: FV
    fy: FV

    @property
    def shape(self):
        return (2 * self.vy.shape[-1], self.vx.shape[-1])


def fv_coefficients(v, w, *, mirror_first=False):
    """:class:`FV` of nodes ``v`` (n,) with weights ``w``. ``mirror_first``: the grid is the
    positive half of a grid symmetric about 0 (the spacing left of the first node is 2 v_0)."""
    d = v[1:] - v[:-1]
    d_left = jnp.concatenate([(2.0 * v[:1]) if mirror_first else d[:1], d])
    d_right = jnp.concatenate([d, d[-1:]])
    A = w * d_right / (d_left + d_right)
    B = w * d_left / (d_left + d_right)
    zero = jnp.zeros_like(v[:1])
    inv_dr = jnp.concatenate([1.0 / d, zero])
    inv_dl = jnp.concatenate([zero, 1.0 / d])
    return FV(A, B, inv_dr, inv_dl, 1.0 / w)


def cluster_parameter(ratio):
    """b with cosh(b) = ratio (≥ 1): the spacing ratio edge/centre of the v_y map."""
    return math.acosh(max(float(ratio), 1.0))


def _log_cosh(x):
    ax = jnp.abs(x)
    return ax + jnp.log1p(jnp.exp(-2.0 * ax)) - math.log(2.0)


def band_grid(n, *, lo, hi, band_lo, band_hi, s_fine, s_coarse, edge):
    """Nodes and weights of a v_x grid on [lo, hi] whose node density is 1/s_coarse outside the band
    [band_lo, band_hi] and 1/s_fine inside it (smooth tanh edges of width ``edge``): the midpoint rule
    in ξ(v) = ∫ρ dv, ρ(v) = 1/s_coarse + (1/s_fine − 1/s_coarse) S(v), with ξ in closed form (log cosh)
    and the nodes ξ(v_j) = (j + ½) ξ(hi)/n found by bisection; w_j = (ξ(hi)/n)/ρ(v_j). Smooth map:
    spectrally accurate for smooth integrands; s_fine = s_coarse gives the uniform midpoint grid."""
    c = 1.0 / s_fine - 1.0 / s_coarse

    def rho(v):
        return 1.0 / s_coarse + 0.5 * c * (jnp.tanh((v - band_lo) / edge) - jnp.tanh((v - band_hi) / edge))

    def xi(v):
        part = lambda b: _log_cosh((v - b) / edge) - _log_cosh((lo - b) / edge)  # noqa: E731
        return (v - lo) / s_coarse + 0.5 * c * edge * (part(band_lo) - part(band_hi))

    total = xi(hi)
    target = (jnp.arange(n) + 0.5) * total / n
    a = jnp.full((n,), 1.0) * lo
    b = jnp.full((n,), 1.0) * hi
    for _ in range(64):
        m = 0.5 * (a + b)
        below = xi(m) < target
        a = jnp.where(below, m, a)
        b = jnp.where(below, b, m)
    v = 0.5 * (a + b)
    return v, (total / n) / rho(v)


def velocity_grid(nx, ny, *, u_lo, u_hi, T_lo, T_hi, mass=1.0, cutoff=6.0, cluster=None, band=None):
    """A :class:`VelocityGrid` for a species of mass ``mass`` whose flow velocity lies in
    [u_lo, u_hi] and temperature in [T_lo, T_hi] (``ny`` even: ny/2 nodes per half-range).

    ``cluster``: the ratio of the v_y spacing at the edge to that at v_y = 0. ``band``: None for
    uniform v_x nodes, or ``(k, r)``: :func:`band_grid` with the fine band [u_lo − kσ_lo, u_hi + kσ_lo]
    (where the coldest distributions, the walls' emission among them, can sit) and the spacing
    outside it r = min((T_hi/T_lo)^{1/2}, ``r``) times the spacing inside. The ranges may be traced
    values (the node arrays are data); ``nx``, ``ny``, ``cutoff``, ``cluster``, ``band`` are static."""
    if ny % 2 or ny < 4:
        raise ValueError(f"vy (velocity nodes in v_y) must be an even integer >= 4, got {ny}")
    if nx < 4:
        raise ValueError(f"vx (velocity nodes in v_x) must be an integer >= 4, got {nx}")
    s_hi = jnp.sqrt(jnp.asarray(T_hi, float) / mass)
    lo = jnp.asarray(u_lo, float) - cutoff * s_hi
    hi = jnp.asarray(u_hi, float) + cutoff * s_hi
    if band is None:
        dx = (hi - lo) / (nx - 1)
        vx = lo + dx * jnp.arange(nx)
        wx = jnp.full((nx,), 1.0) * dx
    else:
        k, rmax = band
        s_lo = jnp.sqrt(jnp.asarray(T_lo, float) / mass)
        ratio = jnp.clip(s_hi / s_lo, 1.0, rmax)
        vx, wx = band_grid(nx, lo=lo, hi=hi, band_lo=jnp.asarray(u_lo, float) - k * s_lo,
                           band_hi=jnp.asarray(u_hi, float) + k * s_lo, s_fine=1.0, s_coarse=ratio, edge=s_lo)
    nh = ny // 2
    if cluster is None:
        raise ValueError("cluster: give the v_y spacing ratio (see kinetic.Discretisation)")
    V = cutoff * s_hi
    if isinstance(cluster, tuple):  # ("asinh", core, per_efold): ξ(v) = v/Δ + ℓ asinh(v/v_c)
        _, core, ell = cluster
        vc = core * jnp.sqrt(jnp.asarray(T_lo, float) / mass)
        D = V / (nh - ell * jnp.arcsinh(V / vc))
        xi_of = lambda v: v / D + ell * jnp.arcsinh(v / vc)  # noqa: E731
        dxi = lambda v: 1.0 / D + ell / jnp.sqrt(vc * vc + v * v)  # noqa: E731
        target = jnp.arange(nh) + 0.5
        v = target * V / nh
        for _ in range(60):
            v = jnp.clip(v - (xi_of(v) - target) / dxi(v), 1e-300, V)
        vy = v
        wy = 1.0 / dxi(v)
        return VelocityGrid(vx, wx, vy, wy, fv_coefficients(vx, wx), fv_coefficients(vy, wy, mirror_first=True))
    b = cluster_parameter(cluster)
    xi = (jnp.arange(nh) + 0.5) / nh
    if b < 1e-8:
        vy = V * xi
        wy = jnp.full((nh,), 1.0 / nh) * V
    else:
        vy = V * jnp.sinh(b * xi) / math.sinh(b)
        wy = V * b * jnp.cosh(b * xi) / math.sinh(b) / nh
    return VelocityGrid(vx, wx, vy, wy, fv_coefficients(vx, wx), fv_coefficients(vy, wy, mirror_first=True))
