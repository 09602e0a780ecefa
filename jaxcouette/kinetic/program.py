r"""The compiled steady solve of one channel: the gas, then every tracer species in the gas's fields
(docs/kinetic.md §3–§4). Pure JAX: ``jit``, ``vmap`` (ensemble members) and differentiation
(implicit, :func:`~.iterate.fixed_point`) compose with it.

Inputs are pytrees of data — :class:`Physics` (α, walls, length, tracer μ, ω, α12), :class:`Design`
(the velocity ranges the grids are built for) and :class:`Start` (initial profiles) — and static
settings (the :class:`~.settings.Discretisation`, the collision laws
(:class:`jaxcouette.models.Laws`, with the preset label ρ as data in :class:`Physics`), the bulk
window).
"""
from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from .grid import velocity_grid
from .iterate import anderson, fixed_point
from .operators import moments
from .reduce import bulk_mask, cell_centres, reduce_gas, reduce_tracer
from .species import Geometry, Walls, channel_map, initial_state

__all__ = ["Physics", "Design", "Start", "Solution", "solve_channel", "grids_of"]


class Physics(NamedTuple):
    """One channel: gas restitution ``alpha``, ``length``, wall x-velocities ``u_walls`` (2,) and
    temperatures ``T_walls`` (2,) (lower, upper); tracer ``mass_ratio``, ``size_ratio``,
    ``alpha12`` (S,) (S = 0: gas only); ``rho``: the preset-family label of the collision laws
    (:func:`jaxcouette.models.model_laws`: data, so every preset runs in one program)."""

    alpha: Any
    length: Any
    u_walls: Any
    T_walls: Any
    mass_ratio: Any
    size_ratio: Any
    alpha12: Any
    rho: Any = 1.0


class Design(NamedTuple):
    """Velocity-grid design ranges: flow velocity [u_lo, u_hi] (all species) and temperature
    [T_lo, T_hi] per species, (1 + S,) with the gas first."""

    u_lo: Any
    u_hi: Any
    T_lo: Any
    T_hi: Any


class Start(NamedTuple):
    """Initial profiles per cell: gas n, u_x, T (K,) and tracer temperatures T1 (S, K)."""

    n: Any
    ux: Any
    T: Any
    T1: Any


class Solution(NamedTuple):
    """Steady state of one channel: gas and tracer states (upwind frame), moments, bulk fields, the
    iteration record (sweeps of the joint iteration and its final relative residual) and the
    velocity grids (stacked over species, the gas first)."""

    X: Any
    X1: Any
    gas: Any
    tracers: Any
    fields: Any
    iterations: Any
    residual: Any
    grids: Any = None


def grids_of(design, physics, disc):
    """The velocity grids of the gas and its tracers, stacked over species (gas first)."""
    masses = jnp.concatenate([jnp.ones((1,)), jnp.asarray(physics.mass_ratio, float)])

    def one(m, tl, th):
        return velocity_grid(disc.vx, disc.vy, u_lo=design.u_lo, u_hi=design.u_hi, T_lo=tl, T_hi=th, mass=m,
                             cutoff=disc.cutoff, cluster=disc.cluster, band=disc.vx_band)

    return jax.vmap(one)(masses, design.T_lo, design.T_hi), masses


def solve_channel(physics, design, start, tol, *, disc, laws, bulk_fraction=0.5, centre_exclusion=0.2,
                  differentiable=False):
    """The steady state of the gas and its tracers in one channel, and their bulk fields
    (:mod:`.reduce`): a :class:`Solution`. The gas and the tracers are iterated together
    (:func:`~.species.channel_map`; the gas never feels the tracers). ``tol`` is data (a pilot
    and the final solve share one compiled program). ``differentiable``: the fixed point carries
    implicit derivatives (:func:`~.iterate.fixed_point`); otherwise plain Anderson iterations
    (not to be differentiated: that would go through the iterations)."""
    K = disc.cells
    L = physics.length
    geom = Geometry(L, L / K, Walls(physics.u_walls, physics.T_walls))
    grids, masses = grids_of(design, physics, disc)
    z = laws.z(physics.alpha, physics.rho)
    mu = jnp.concatenate([jnp.ones((1,)), jnp.asarray(physics.mass_ratio, float)])
    om = jnp.concatenate([jnp.ones((1,)), jnp.asarray(physics.size_ratio, float)])
    a12 = jnp.concatenate([jnp.reshape(physics.alpha, (1,)), jnp.asarray(physics.alpha12, float)])

    def rates(chi, s):
        r = laws.rates(chi, physics.rho, alpha=physics.alpha, alpha12=a12[s], mass_ratio=mu[s], size_ratio=om[s])
        return r[0], r[1]

    S = physics.mass_ratio.shape[-1]
    T0 = jnp.concatenate([start.T[None], jnp.reshape(start.T1, (S, K))], 0)
    X0 = jax.vmap(lambda g, m, T: initial_state(g, geom, m, start.n, start.ux, T))(grids, masses, T0)
    phi = lambda Xs: channel_map(Xs, grids, geom, masses, rates, z)  # noqa: E731
    if differentiable:
        Xs, info = fixed_point(phi, X0, m=disc.anderson, tol=tol, max_iter=disc.max_iter, gmres_tol=disc.gmres_tol,
                               gmres_restart=disc.gmres_restart, gmres_maxiter=disc.gmres_maxiter)
    else:
        Xs, info = anderson(phi, X0, m=disc.anderson, tol=tol, max_iter=disc.max_iter)
    mos = jax.vmap(lambda X, g, m: moments(X, g, m))(Xs, grids, masses)
    mo = jax.tree_util.tree_map(lambda a: a[0], mos)
    y = cell_centres(L, K)
    bulk = bulk_mask(K, bulk_fraction)
    fields, aux = reduce_gas(mo, y, bulk, centre_exclusion)
    if S == 0:
        return Solution(Xs[0], None, mo, None, fields, info.iterations, info.residual, grids)
    mo1 = jax.tree_util.tree_map(lambda a: a[1:], mos)
    f1 = jax.vmap(lambda m1, mass: reduce_tracer(m1, mo, aux, mass))(mo1, masses[1:])
    fields = dict(fields, **f1)
    return Solution(Xs[0], Xs[1:], mo, mo1, fields, info.iterations, info.residual, grids)
