r"""The trace condition of the gas, solved for the shear rate: :math:`a^2(\gamma; z)` (docs/theory.md §5.2-§5.3).

The trace :math:`P_{xx}+P_{yy}+P_{zz} = 3p`, i.e. :math:`\Lambda(a,\gamma,z) = 1`, gives :math:`a^2`
explicitly,

.. math::

    a^2(\gamma; z) = \frac{3z/(1+z) - 2F_{0,0}(\gamma,z) - F_{1,0}(\gamma,z)}{2/(1+z)^3 + F_{1,2}(\gamma,z)},

with the threshold :math:`a_{th}^2 = \tfrac32 z(1+z)^2` (γ = 0, uniform shear flow) and the slope
:math:`S_{th} = d(a^2)/d\gamma` there. These are the unchecked, traceable cores shared by the critical
point (:mod:`jaxcouette.critical`) and the gas solve (:mod:`jaxcouette.gas`); the checked public
functions are :func:`jaxcouette.gas_a2`, :func:`jaxcouette.threshold_shear` and
:func:`jaxcouette.threshold_slope`.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .quadrature import get_rule
from .special import gaussian_averages, sigma_kernel

__all__ = ["a2_nodes", "a2_from_nodes", "a2_of_gamma", "threshold_a2", "slope_at_threshold",
           "slope_at_threshold_closed"]


def a2_nodes(z, rule):
    """γ-independent part of :func:`a2_of_gamma` at ``z``: σ(w_i)² on the nodes and the node weights.

    With x = (1+z)w: F₀₀ = Σ W_i (A−1)/b, F₁₀ = Σ W_i (Φ₂−1)/b, F₁₂ = Σ W_i x_i² (Φ₂−1)/b³.
    Computed once per root search (only ψ = γσ² changes between Newton iterations).
    """
    x_np, W_np = get_rule(rule).nodes()
    x = jnp.asarray(x_np)
    b = (1.0 + z)[..., None]
    sig2 = sigma_kernel(x / b, z[..., None]) ** 2
    # the node sums as two matrix products with constant weights: the averages are evaluated once
    # into a buffer that both products read (three separate reductions would each recompute them)
    return sig2, jnp.asarray(W_np), jnp.asarray(np.stack([W_np, W_np * x_np**2], axis=-1))


def a2_from_nodes(gamma, z, nodes):
    """a²(γ; z) from the precomputed :func:`a2_nodes` (elementwise in γ, z)."""
    sig2, w0, w1 = nodes
    Am1, Pm1 = gaussian_averages(gamma[..., None] * sig2, ("Am1", "Phi2m1"))
    b = 1.0 + z
    F00 = (Am1 @ w0) / b
    S1 = Pm1 @ w1
    F10, F12 = S1[..., 0] / b, S1[..., 1] / b**3
    return (3.0 * z / (1.0 + z) - 2.0 * F00 - F10) / (2.0 / (1.0 + z) ** 3 + F12)


def a2_of_gamma(gamma, z, rule):
    """a²(γ; z), broadcasting γ and z (unchecked core)."""
    gamma, z = jnp.broadcast_arrays(jnp.asarray(gamma, dtype=float), jnp.asarray(z, dtype=float))
    return a2_from_nodes(gamma, z, a2_nodes(z, rule))


def threshold_a2(z):
    """a_th² = (3/2) z (1+z)²."""
    return 1.5 * z * (1.0 + z) ** 2


def slope_at_threshold(z, rule):
    """S_th = d(a²)/dγ at γ = 0, by forward-mode differentiation of :func:`a2_of_gamma`."""
    return jax.jvp(lambda g: a2_of_gamma(g, z, rule), (jnp.zeros_like(z),), (jnp.ones_like(z),))[1]


def slope_at_threshold_closed(z):
    """docs/theory.md §5.3 closed form of S_th (starting values only; z J₂₂ switched to 24 z below 1e-3)."""
    b, c, d = 1.0 + z, 1.0 + 1.5 * z, 1.0 + 2.0 * z
    J02 = 2.0 / (b * c * d)
    small = z < 1e-3
    zs = jnp.where(small, 1.0, z)
    zJ22 = jnp.where(small, 24.0 * z, 8.0 / zs * (b**-3 - 2.0 * c**-3 + d**-3))
    return b**6 / 4.0 * (10.0 * J02 / b**3 + 9.0 * zJ22 / b)
