r"""The sweep maps Φ of the gas and of a tracer species (docs/kinetic.md §3; the kinetic model of
docs/theory.md §1.1–§1.2, the operator of the DSMC, :class:`jaxcouette.dsmc.BGKDrag`).

Gas (m2 = 1, c = 1): relaxation rate ν = n T^{1/2} towards the local Maxwellian (n, u, T), drag
ζ = z ν about u. Tracer j (mass μ, driven by the gas fields n2, u2, T2 of the converged gas):
relaxation rate ν̄12 = β(χ) ν2 towards f12 with u12 = μ12 u1 + μ21 u2,
T12 = T1 + 2μ12μ21[(T2 − T1) + |u1 − u2|²/6], drag ζ12 = z1(χ) ν2 about u1, χ = T1/T2 per cell,
with the laws β, z1 of the model (presets or a :class:`~jaxcouette.models.CustomModel`).

One application of Φ: moments of the current state → collision rates, targets and lagged v_y drag
→ wall emission from the current outflow → one :func:`~.operators.sweep` → the result rescaled to
mean density 1 (at the fixed point that factor is 1: the discrete equations conserve mass).
"""
from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from .operators import (apply_tridiag, cell_sigma, drag_coeffs, maxwellian, moments, sweep, wall_emission,
                        wall_shape)

__all__ = ["Walls", "Geometry", "collide_and_sweep", "gas_map", "tracer_map", "channel_map", "initial_state", "TINY"]

TINY = 1e-12


class Walls(NamedTuple):
    """Diffuse walls: x-velocities (lower, upper) and temperatures (lower, upper)."""

    u: Any
    T: Any


class Geometry(NamedTuple):
    """Channel length L, cell width Δy and the walls."""

    length: Any
    dy: Any
    walls: Walls


def _mean_density(X, grid):
    return jnp.mean(moments(X, grid, 1.0, full=False).n)


def collide_and_sweep(X, grid, geom, mass, lam, zeta, u_drag, target):
    """Φ given the per-cell collision rate ``lam``, drag rate ``zeta``, drag centre ``u_drag`` (K,)
    and relaxation target (2, 2, K, Nh, Nx) of a species of mass ``mass``."""
    vy = jnp.broadcast_to(grid.vy, grid.vy.shape)
    sub, dg, sup = drag_coeffs(vy, grid.fy)
    DyX = apply_tridiag(sub[:, None], dg[:, None], sup[:, None], X, axis=-2)
    zs = cell_sigma(zeta)
    ls = cell_sigma(lam)
    S = ls[None, :, :, None, None] * target + 0.5 * zs[None, :, :, None, None] * DyX
    lam2 = jnp.stack([ls, ls + zs])
    shapes = jnp.stack([wall_shape(grid, geom.walls.u[0], geom.walls.T[0], mass),
                        wall_shape(grid, geom.walls.u[1], geom.walls.T[1], mass)])
    emis = wall_emission(X, grid, shapes, geom.walls.T, mass)
    Xn = sweep(S, lam2, zs, cell_sigma(u_drag), emis, grid, geom.dy)
    return Xn / _mean_density(Xn, grid)


def gas_map(X, grid, geom, z):
    """Φ of the gas (mass 1): ν = n T^{1/2}, ζ = z ν, target the local Maxwellian."""
    mo = moments(X, grid, 1.0, full=False)
    n = jnp.maximum(mo.n, TINY)
    T = jnp.maximum(mo.T, TINY)
    nu = n * jnp.sqrt(T)
    target = maxwellian(n, mo.ux, mo.uy, T, grid)
    return collide_and_sweep(X, grid, geom, 1.0, nu, z * nu, mo.ux, target)


def tracer_map(X, grid, geom, gas, rates, mass):
    """Φ of a tracer of mass ``mass`` in the gas fields ``gas`` (n2, u2x, u2y, T2 per cell);
    ``rates(chi) -> (beta, z1)``. With the tracer's own fields as ``gas``, mass 1 and rates
    (1, z) it is :func:`gas_map` (u12 = u, T12 = T)."""
    n2, u2x, u2y, T2 = gas
    mo = moments(X, grid, mass, full=False)
    n1 = jnp.maximum(mo.n, TINY)
    T1 = jnp.maximum(mo.T, TINY)
    chi = T1 / T2
    beta, z1 = rates(chi)
    nu2 = n2 * jnp.sqrt(T2)
    mu12 = mass / (1.0 + mass)
    mu21 = 1.0 - mu12
    dux, duy = mo.ux - u2x, mo.uy - u2y
    T12 = T1 + 2.0 * mu12 * mu21 * ((T2 - T1) + (dux * dux + duy * duy) / 6.0)
    u12x = mu12 * mo.ux + mu21 * u2x
    u12y = mu12 * mo.uy + mu21 * u2y
    target = maxwellian(n1, u12x, u12y, T12 / mass, grid)
    return collide_and_sweep(X, grid, geom, mass, beta * nu2, z1 * nu2, mo.ux, target)


def channel_map(Xs, grids, geom, masses, rates, z):
    """Φ of the gas and all its tracers at once (species axis first: the gas, then the tracers;
    ``grids`` and ``masses`` stacked the same way): every tracer is driven by the current gas
    iterate, and the gas by itself (so it converges independently of the tracers: they never act
    on it). ``rates(chi, s) -> (beta, z1)`` for tracer s (index from 1)."""
    mo = moments(Xs[0], jax.tree_util.tree_map(lambda a: a[0], grids), 1.0, full=False)
    gas = (jnp.maximum(mo.n, TINY), mo.ux, mo.uy, jnp.maximum(mo.T, TINY))
    S1 = Xs.shape[0]

    def one(X, grid, mass, s):
        def r(chi):
            b, z1 = rates(chi, s)
            return jnp.where(s == 0, 1.0, b), jnp.where(s == 0, z, z1)

        return tracer_map(X, grid, geom, gas, r, mass)

    return jax.vmap(one)(Xs, grids, masses, jnp.arange(S1))


def initial_state(grid, geom, mass, n, ux, T):
    """Local Maxwellians (upwind frame) with the per-cell profiles n, u_x, T (K,)."""
    X = maxwellian(n, ux, jnp.zeros_like(ux), T / mass, grid)
    return X / _mean_density(X, grid)
