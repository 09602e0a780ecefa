r"""The six classes of steady Couette flow of a granular gas (the seed paper's introduction;
docs/theory.md §3 and docs/kinetic.md §7).

In the bulk, T2(s) = T0 + c1 s − m2 γ s² (docs/theory.md §3, with the linear term that unequal
walls allow; c1 = ∂_sT2 at the reference plane s = 0). Viscous heating and collisional cooling
fix the sign of γ (γ > 0 above a_th, < 0 below); the walls, through their temperatures and
speeds, fix where the extremum s* = c1/(2 m2 γ) lies. A channel whose walls sit at s_lower < s_upper
(in the scaled coordinate, measured from the same reference) is in one of six classes:

====  =========================================================================================
code  class
====  =========================================================================================
0     γ > 0, temperature maximum inside the channel (s_lower < s* < s_upper)
1     γ > 0, maximum outside: T monotonic across the channel (heating, asymmetric walls)
2     γ < 0, temperature minimum inside the channel
3     γ < 0, minimum outside: T monotonic (cooling, asymmetric walls)
4     γ = 0, uniform temperature (c1 = 0): uniform shear flow (USF)
5     γ = 0, linear temperature (c1 ≠ 0): uniform heat flux (the "LTu" class)
====  =========================================================================================

γ = 0 and c1 = 0 are decided with the tolerances ``gamma_tol`` and ``slope_tol`` (absolute, in the
units of γ and of ∂_sT2), because a measured or computed γ is never exactly zero.
"""
from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ._config import is_concrete
from ._validate import check_real

__all__ = ["COUETTE_CLASSES", "classify_couette", "extremum_position"]

#: names of the classes by code
COUETTE_CLASSES = (
    "gamma > 0, temperature maximum inside the channel",
    "gamma > 0, maximum outside the channel (monotonic temperature)",
    "gamma < 0, temperature minimum inside the channel",
    "gamma < 0, minimum outside the channel (monotonic temperature)",
    "gamma = 0, uniform temperature (uniform shear flow)",
    "gamma = 0, linear temperature (uniform heat flux, LTu)",
)


def extremum_position(gamma, *, slope, mass=1.0):
    """s* = c1/(2 m γ): the position of the bulk temperature extremum, with c1 = ``slope`` = ∂_sT at
    s = 0 (±inf where γ = 0 and c1 ≠ 0; NaN where both vanish)."""
    g = jnp.asarray(gamma, dtype=float)
    c1 = jnp.asarray(slope, dtype=float)
    return c1 / (2.0 * mass * g)


def classify_couette(gamma, *, slope, s_lower, s_upper, mass=1.0, gamma_tol=1e-6, slope_tol=1e-6):
    r"""Class code (0…5, see :data:`COUETTE_CLASSES`) of a steady Couette state from its bulk
    parameters: ``gamma`` γ, ``slope`` c1 = ∂_sT2 at the reference plane s = 0, and the wall
    positions ``s_lower`` < ``s_upper`` in the scaled coordinate measured from the same plane.

    Array inputs broadcast (an int32 array comes back); ``jit``/``vmap``-able. The extremum counts
    as inside when s_lower < s* < s_upper. Invalid input raises ValueError on concrete values."""
    check_real("gamma", gamma)
    check_real("slope", slope)
    check_real("s_lower", s_lower)
    check_real("s_upper", s_upper)
    check_real("gamma_tol", gamma_tol, 0.0)
    check_real("slope_tol", slope_tol, 0.0)
    if is_concrete(s_lower, s_upper) and np.any(np.asarray(s_upper, float) <= np.asarray(s_lower, float)):
        raise ValueError(f"s_upper must exceed s_lower, got s_lower = {s_lower!r}, s_upper = {s_upper!r}")
    xp = np if is_concrete(gamma, slope, s_lower, s_upper, mass, gamma_tol, slope_tol) else jnp
    g = xp.asarray(gamma, dtype=float)
    c1 = xp.asarray(slope, dtype=float)
    flat = xp.abs(g) <= gamma_tol
    gs = xp.where(flat, 1.0, g)
    s_star = c1 / (2.0 * mass * gs)
    inside = (s_star > s_lower) & (s_star < s_upper)
    code = xp.where(g > 0, xp.where(inside, 0, 1), xp.where(inside, 2, 3))
    code = xp.where(flat, xp.where(xp.abs(c1) <= slope_tol, 4, 5), code)
    return code.astype(xp.int32)
