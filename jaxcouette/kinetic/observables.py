r"""(a, γ, χ) of the solver as a differentiable, jit-able function of the physical parameters: the
model a fit of DSMC (or experimental) data in finite channels can use (docs/kinetic.md §5).

``bulk_observables(wall_speed, *, length, alpha, ...)`` solves the channel at every wall speed (one
``vmap``-ed program) and reduces each solution exactly as the DSMC measurement does. Derivatives
with respect to α, α12, μ, ω, the wall speeds, the wall temperature and the length are implicit
(the adjoint or tangent linear system of the steady state, solved by GMRES; never reverse mode
through the iterations), at fixed velocity grids: the grids are data of the call
(``design``), built from the settings, not from the solution. Pass the same ``design`` to
compare with finite differences.
"""
from __future__ import annotations

import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._config import check_float64
from ..models import model_laws
from .program import Design, Physics, Start, solve_channel
from .settings import Discretisation

__all__ = ["Observables", "bulk_observables", "design_for", "traced_design", "traced_start"]


class Observables(NamedTuple):
    """Bulk values of the solver per wall speed: ``a``, ``gamma``, ``eta`` (E,), ``chi`` (E, S), or
    (E,) for one tracer given as a number, or None without tracers; ``fields``: every bulk field of
    the reduction (the names of :class:`jaxcouette.dsmc.Measurement`, tracer fields (E, S)), all
    differentiable; ``iterations`` and ``residual`` of each steady solve (no derivatives)."""

    a: Any
    gamma: Any
    chi: Any
    eta: Any
    fields: Any
    iterations: Any
    residual: Any


def traced_design(u_walls, T_walls, S):
    """The generous pilot ranges of :func:`~.solve.heuristic_design` as a traceable function of the
    walls (E, 2): flow velocities between the walls, T in [min T_w / 2, max T_w + ΔU²/24] for every
    species (gradient-free: grids are fixed data)."""
    u_walls = jax.lax.stop_gradient(u_walls)
    T_walls = jax.lax.stop_gradient(T_walls)
    dU = u_walls[:, 1] - u_walls[:, 0]
    lo = 0.5 * jnp.min(T_walls, 1)
    hi = jnp.max(T_walls, 1) + dU * dU / 24.0
    rep = lambda v: jnp.repeat(v[:, None], S + 1, axis=1)  # noqa: E731
    return Design(jnp.min(u_walls, 1), jnp.max(u_walls, 1), rep(lo), rep(hi))


def traced_start(u_walls, T_walls, length, K, S):
    """Initial profiles (traceable; the steady state does not depend on them)."""
    u_walls = jax.lax.stop_gradient(u_walls)
    T_walls = jax.lax.stop_gradient(T_walls)
    x = (jnp.arange(K) + 0.5) / K - 0.5
    ux = 0.8 * (u_walls[:, :1] + (u_walls[:, 1:] - u_walls[:, :1]) * (x + 0.5))
    dU = u_walls[:, 1] - u_walls[:, 0]
    Tw = T_walls[:, :1] + (T_walls[:, 1:] - T_walls[:, :1]) * (x + 0.5)
    Tp = Tw + (dU * dU / 60.0)[:, None] * (1.0 - 4.0 * x * x) + 0.1 * jnp.mean(T_walls, 1, keepdims=True)
    n = 1.0 / Tp
    n = n / jnp.mean(n, 1, keepdims=True)
    del length
    return Start(n, ux, Tp, jnp.repeat(Tp[:, None, :], S, axis=1))


@functools.lru_cache(maxsize=16)
def _program(disc, laws, bulk_fraction, centre_exclusion):
    fn = functools.partial(solve_channel, disc=disc, laws=laws, bulk_fraction=bulk_fraction,
                           centre_exclusion=centre_exclusion, differentiable=True)
    return jax.jit(jax.vmap(fn, in_axes=(0, 0, 0, None)))  # (compiler options: top-level jit only)


def bulk_observables(wall_speed, *, length, alpha, alpha12=None, mass_ratio=None, size_ratio=1.0, model="gk",
                     wall_temperature=1.0, discretisation=None, design=None, start=None, bulk_fraction=0.5,
                     centre_exclusion=0.2):
    r"""(a, γ, χ, η*, ...) of the kinetic solution at each wall speed: :class:`Observables`.

    Args:
        wall_speed: U_w, a number or a 1-d array (E,) — the walls move at ∓U_w/2.
        length, alpha, alpha12 (default α), mass_ratio (None, a number or one per species (S,)),
            size_ratio, wall_temperature: numbers (or per-species arrays for the tracer
            parameters); all of them may be traced and differentiated.
        model: preset name, :class:`~jaxcouette.models.CollisionModel` or
            :class:`~jaxcouette.models.CustomModel` (static).
        discretisation: :class:`~jaxcouette.kinetic.Discretisation` (default: the solver's
            ``DEFAULT``; static).
        design: velocity-grid ranges (:class:`~.program.Design` with a leading member axis, e.g.
            from :func:`design_for`); None: :func:`traced_design` (generous ranges, so somewhat
            coarser effective grids). Held fixed under differentiation.
        start: initial profiles (:class:`~.program.Start`, e.g. from :func:`design_for`); None:
            :func:`traced_start`.

    Differentiable (``jax.grad``, ``jax.jvp``) in every numeric argument by implicit
    differentiation of the steady state; ``jit``-able; inputs of wrong shape or type raise
    ``ValueError`` naming the argument.
    """
    from .settings import DEFAULT

    check_float64(wall_speed, length, alpha, alpha12, mass_ratio, size_ratio, wall_temperature,
                  names=("wall_speed", "length", "alpha", "alpha12", "mass_ratio", "size_ratio", "wall_temperature"))
    disc = DEFAULT if discretisation is None else discretisation
    if not isinstance(disc, Discretisation):
        raise ValueError(f"discretisation must be a kinetic.Discretisation, got {type(disc).__name__}")
    laws, rho = model_laws(model)
    U = jnp.atleast_1d(jnp.asarray(wall_speed, dtype=float))
    if U.ndim != 1:
        raise ValueError(f"wall_speed must be a number or a 1-d array, got shape {U.shape}")
    E = U.shape[0]
    scalar_tracer = mass_ratio is not None and np.ndim(mass_ratio) == 0
    if mass_ratio is None:
        mu = jnp.zeros((0,))
        om = jnp.zeros((0,))
        a12 = jnp.zeros((0,))
    else:
        mu = jnp.atleast_1d(jnp.asarray(mass_ratio, dtype=float))
        if mu.ndim != 1:
            raise ValueError(f"mass_ratio must be a number or a 1-d array (one per species), got shape {mu.shape}")
        om = jnp.broadcast_to(jnp.asarray(size_ratio, dtype=float), mu.shape)
        a12 = jnp.broadcast_to(jnp.asarray(alpha if alpha12 is None else alpha12, dtype=float), mu.shape)
    S = mu.shape[0]
    al = jnp.asarray(alpha, dtype=float)
    L = jnp.asarray(length, dtype=float)
    Tw = jnp.asarray(wall_temperature, dtype=float)
    for name, v in (("alpha", al), ("length", L), ("wall_temperature", Tw)):
        if v.ndim:
            raise ValueError(f"{name} must be a number here (one channel per wall speed), got shape {v.shape}")
    u_walls = jnp.stack([-0.5 * U, 0.5 * U], -1)
    T_walls = jnp.broadcast_to(Tw, (E, 2))
    rep = lambda v: jnp.broadcast_to(v, (E,) + jnp.shape(v))  # noqa: E731
    phys = Physics(rep(al), rep(L), u_walls, T_walls, rep(mu), rep(om), rep(a12), jnp.full((E,), rho))
    if design is None:
        design = traced_design(u_walls, T_walls, S)
    if start is None:
        start = traced_start(u_walls, T_walls, L, disc.cells, S)
    design = jax.tree_util.tree_map(lambda x: jax.lax.stop_gradient(jnp.asarray(x, dtype=float)), design)
    start = jax.tree_util.tree_map(lambda x: jax.lax.stop_gradient(jnp.asarray(x, dtype=float)), start)
    sol = _program(disc, laws, float(bulk_fraction), float(centre_exclusion))(phys, design, start,
                                                                             jnp.asarray(disc.tol, dtype=float))
    chi = sol.fields.get("chi") if S else None
    if chi is not None and scalar_tracer:
        chi = chi[:, 0]
    return Observables(sol.fields["a"], sol.fields["gamma"], chi, sol.fields["eta"], sol.fields, sol.iterations,
                       sol.residual)


def design_for(wall_speed, *, length, alpha, alpha12=None, mass_ratio=None, size_ratio=1.0, model="gk",
               wall_temperature=1.0, discretisation=None):
    """Velocity-grid design and initial profiles for :func:`bulk_observables` from a pilot solve
    (concrete values; the same procedure as :func:`~jaxcouette.kinetic.solve_couette`):
    ``(design, start)`` with a leading axis over the wall speeds."""
    from .settings import DEFAULT
    from .solve import physics_of, pilot_design

    disc = DEFAULT if discretisation is None else discretisation
    U = np.atleast_1d(np.asarray(wall_speed, dtype=float))
    sysm, phys, _ = physics_of(alpha=float(alpha), wall_speed=U, length=float(length),
                               wall_temperature=float(wall_temperature), mass_ratio=mass_ratio, size_ratio=size_ratio,
                               alpha12=alpha12, model=model)
    design, start = pilot_design(disc, phys, model_laws(sysm.model)[0])
    return design, start
