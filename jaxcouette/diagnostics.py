"""Small diagnostics of the solvers' internals, for tests, benchmarks and curious users.

These expose what the solvers do inside (iteration counts, the residual left at the root) without
reaching into private code; they are not needed for ordinary use.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from . import cache
from ._config import is_concrete
from ._validate import check_real
from .critical import critical_safe
from .gas import gamma_bracket
from .models import resolve_z
from .quadrature import get_rule
from .roots import newton_bisect
from .system import resolve

__all__ = ["GammaIterations", "gamma_iterations"]


class GammaIterations(NamedTuple):
    """γ(a) with the cost of its root search.

    Attributes:
        gamma: the root; iterations: Newton–bisection iterations used per point (budget 60);
        residual: a²(γ; z) − a² at the root (rounding level on success).
    """

    gamma: jax.Array
    iterations: jax.Array
    residual: jax.Array


def gamma_iterations(a, *, alpha=None, z=None, model=None, rule="default", system=None):
    """γ(a) by the same bracket, start and stopping rules as :func:`jaxcouette.solve_gas`,
    returning the iteration count of every point (one program for the whole batch, no blocking).
    ``a`` must lie at or above a_c; arguments (``system`` too) as :func:`~jaxcouette.solve_gas`."""
    alpha, z, model = resolve(system, "gamma_iterations", alpha=alpha, z=z, model=model).values()
    cache.configure()
    check_real("a", a, 0.0, None)
    zz = resolve_z(alpha, z, model, check=is_concrete(a, alpha, z))
    return _iterations(jnp.asarray(a, dtype=float), zz, get_rule(rule))


def _iterations_fn(a, z, rule):
    a, z = jnp.broadcast_arrays(a, z)
    gc, _, _ = critical_safe(z, rule)
    f, lo, hi, x0, ftol = gamma_bracket(a, z, gc, rule)
    g, its = newton_bisect(f, lo, hi, x0, ftol=ftol, return_iterations=True)
    return GammaIterations(g, its, f(g))


_iterations = jax.jit(_iterations_fn, static_argnums=2)
