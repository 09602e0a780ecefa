r"""Threshold and critical point of the gas (docs/theory.md §5.3, §6), with their own implicit derivatives.

* Threshold (γ = 0, uniform shear flow): :math:`a_{th} = [\tfrac32 z(1+z)^2]^{1/2}`; the slope
  :math:`S_{th} = d(a^2)/d\gamma|_0`.
* Critical point of the principal-value branch: going down from γ = 0, :math:`a^2(\gamma)`
  decreases from :math:`a_{th}^2` to a first local minimum :math:`a_c^2` at :math:`\gamma_c < 0`; no
  continued solution exists for :math:`a < a_c`. For :math:`z < z^* \approx 0.0721` :math:`a^2`
  reaches 0 first, at :math:`\gamma_0`: then :math:`\gamma_c = \gamma_0`, :math:`a_c = 0`
  (``a2_zero = True``). For z = 0 there is no γ < 0 branch: (0, 0).

Derivatives (``jax.custom_jvp``; exact to root tolerance, any order, forward and reverse):

.. math::

    \partial_\gamma a^2(\gamma_c, z) = 0 \;\Rightarrow\;
    \frac{d\gamma_c}{dz} = -\frac{\partial_{\gamma z} a^2}{\partial_{\gamma\gamma} a^2},\qquad
    \frac{d a_c^2}{dz} = \partial_z a^2(\gamma_c, z) \quad\text{(envelope theorem)};

    a^2(\gamma_0, z) = 0 \;\Rightarrow\; \frac{d\gamma_0}{dz} = -\frac{\partial_z a^2}{\partial_\gamma a^2},
    \qquad a_c \equiv 0.

At z = 0 (no branch) and where the scan finds no minimum the tangents are 0.
"""
from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import cache
from .programs import stored_jit
from ._batching import bucket_size, host
from ._config import is_concrete
from .models import resolve_z
from .quadrature import get_rule
from .result import Result
from .roots import regula_falsi
from .system import resolve
from .trace import a2_of_gamma, slope_at_threshold, threshold_a2

__all__ = ["CriticalPoint", "threshold_shear", "threshold_slope", "critical_point", "critical_core",
           "critical_for", "safe_sqrt"]

# Critical-point scan: geometric grid of gamma in [-G_MAX(z), -G_MIN].
_SCAN_POINTS = 96
_G_MIN = 1e-4
_CRITICAL_ITERATIONS = 40  # budget of the regula falsi on ∂γ a² = 0 (or a² = 0), after the two ends


class CriticalPoint(NamedTuple):
    """Threshold and critical point of the gas at one z (a pytree; fields have the shape of z).

    Attributes:
        z: ζ/ν; a_th: threshold shear rate (γ = 0); gamma_c, a_c: critical point of the γ < 0
        branch; a2_zero: True where a² reaches 0 before a minimum (z < z*; then a_c = 0,
        gamma_c = γ₀); result: :class:`~jaxcouette.Result` code (INVALID_INPUT for bad z);
        converged: ``result == SUCCESS``.
    """

    z: jax.Array
    a_th: jax.Array
    gamma_c: jax.Array
    a_c: jax.Array
    a2_zero: jax.Array
    result: jax.Array
    converged: jax.Array


def safe_sqrt(x):
    """√x with a finite derivative where x = 0 (whose tangent is 0 there, e.g. a_c = 0)."""
    pos = x > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, x, 1.0)), 0.0)


# ----------------------------------------------------------------------------- the search
def _search(z, rule):
    """(γ_c, a_c², a2_zero as 0./1.) by a geometric scan and a safeguarded Newton refinement."""
    z = jnp.asarray(z, dtype=float)
    g_max = 0.3 + z**2
    t = jnp.asarray(np.linspace(0.0, 1.0, _SCAN_POINTS))
    grid = -_G_MIN * (g_max[..., None] / _G_MIN) ** t  # (..., K): from -1e-4 down to -g_max
    a2g = a2_of_gamma(grid, z[..., None], rule)
    a2_prev = jnp.concatenate([threshold_a2(z)[..., None], a2g[..., :-1]], axis=-1)
    g_prev = jnp.concatenate([jnp.zeros(z.shape + (1,)), grid[..., :-1]], axis=-1)
    rising = a2g > a2_prev  # a² increases as γ decreases past the minimum
    nonpos = a2g <= 0.0
    hit = rising | nonpos
    k = jnp.argmax(hit, axis=-1)
    found = jnp.any(hit, axis=-1)
    take = lambda arr, i: jnp.take_along_axis(arr, i[..., None], axis=-1)[..., 0]  # noqa: E731
    is_zero = take(nonpos, k)
    # bracket: zero crossing in [grid[k], g_prev[k]]; minimum in [grid[k], grid[k-2]]
    lo = take(grid, k)
    hi_zero = take(g_prev, k)
    hi_min = take(g_prev, jnp.maximum(k - 1, 0))
    hi_min = jnp.where(k >= 2, take(grid, jnp.maximum(k - 2, 0)), hi_min)
    # One root search serves both cases: on a² = 0 over its sign-change bracket (kind "zero"), or
    # on the stationarity condition ∂γ a² = 0 over the bracket of the minimum (kind "min"; ∂γ a² < 0
    # below γ_c, > 0 above), by regula falsi (Illinois): it needs ∂γ a² but not ∂²γ a² (a Newton
    # iteration on ∂γ a² = 0 compiled a second-order copy of the Gaussian averages), brings either
    # to rounding level (a golden-section search on a² itself would stop at ~sqrt(eps) of a flat
    # minimum), and returns a² at the root from the same evaluation.
    hi = jnp.where(is_zero, hi_zero, hi_min)
    a2_fn = lambda g: a2_of_gamma(g, z, rule)  # noqa: E731

    def target(g):
        v, s = jax.jvp(a2_fn, (g,), (jnp.ones_like(g),))
        return jnp.where(is_zero, v, s), v

    g_best, a2_best = regula_falsi(target, lo, hi, max_iter=_CRITICAL_ITERATIONS)
    a2_best = jnp.where(is_zero, 0.0, a2_best)
    gc = jnp.where(found, g_best, -g_max)
    a2c = jnp.where(is_zero | ~found, 0.0, a2_best)
    elastic = z == 0
    gc = jnp.where(elastic, 0.0, gc)
    a2c = jnp.where(elastic, 0.0, a2c)
    kind = jnp.where(found & ~elastic, jnp.where(is_zero, 1.0, 0.0), -1.0)  # 1 zero, 0 min, -1 none
    return gc, jnp.maximum(a2c, 0.0), kind


@functools.partial(jax.custom_jvp, nondiff_argnums=(1,))
def critical_core(z, rule):
    """(γ_c, a_c², kind) at ``z >= 0`` inside a trace (unchecked); kind = 1. where a² reaches 0
    first (a_c = 0), 0. at a minimum, -1. where there is no branch (z = 0). Differentiable in z
    by the implicit rules of the module docstring."""
    return _search(z, rule)


@critical_core.defjvp
def _critical_core_jvp(rule, primals, tangents):
    (z,), (dz,) = primals, tangents
    gc, a2c, kind = critical_core(z, rule)
    one = jnp.ones_like(gc)
    f = lambda g, zz: a2_of_gamma(g, zz, rule)  # noqa: E731
    d_g = lambda g, zz: jax.jvp(lambda x: f(x, zz), (g,), (one,))[1]  # noqa: E731
    a2_g, a2_gg = jax.jvp(lambda g: d_g(g, z), (gc,), (one,))
    a2_z = jax.jvp(lambda zz: f(gc, zz), (z,), (dz,))[1]  # ∂z a² · dz
    a2_gz = jax.jvp(lambda zz: d_g(gc, zz), (z,), (dz,))[1]  # ∂γz a² · dz
    is_zero, is_min = kind == 1.0, kind == 0.0
    safe = lambda d: jnp.where(d != 0, d, 1.0)  # noqa: E731
    dgc = jnp.where(is_zero, -a2_z / safe(a2_g), jnp.where(is_min, -a2_gz / safe(a2_gg), 0.0))
    da2c = jnp.where(is_min, a2_z, 0.0)
    return (gc, a2c, kind), (dgc, da2c, jnp.zeros_like(kind))


def critical_safe(z, rule):
    """:func:`critical_core` at ``z`` of any value: invalid z (NaN, negative) get a placeholder
    (their solves are NaN anyway); used inside the solve programs."""
    z = jnp.asarray(z, dtype=float)
    ok = (z >= 0) & jnp.isfinite(z)
    return critical_core(jnp.where(ok, z, 0.25), rule)


_critical_safe_jit = stored_jit(critical_safe, static_argnums=1, name="critical_point")


_CRITICAL_MEMO: dict = {}


def critical_for(z, rule):
    """(γ_c, a_c², kind) for concrete ``z`` (any shape) as numpy arrays, computed once per distinct value.

    A sweep in a at fixed z, or a grid a × α, then pays for as many critical points as there are
    distinct z — not one per point — and the search compiles once per bucket of distinct values,
    separately from (and shared by) every solve program. Values already computed in this process
    (any earlier call, gas or impurity) are not computed again. No derivative: concrete calls are
    never differentiated.
    """
    z = host(z)
    r = get_rule(rule)
    flat = z.ravel()
    if flat.size == 0:
        e = np.zeros(z.shape)
        return e, e, e
    zu, inv = np.unique(flat, return_inverse=True)
    key = lambda v: (r, float(v) if np.isfinite(v) else repr(float(v)))  # noqa: E731 - NaN != NaN
    missing = [v for v in zu if key(v) not in _CRITICAL_MEMO]
    if missing:
        zm = np.asarray(missing)
        nb = bucket_size(zm.size)
        zp = np.concatenate([zm, np.full(nb - zm.size, zm[-1])])
        with cache.guard():
            out = [np.asarray(v) for v in _critical_safe_jit(zp, r)]
        for i, v in enumerate(zm):
            _CRITICAL_MEMO[key(v)] = tuple(float(o[i]) for o in out)
    vals = np.array([_CRITICAL_MEMO[key(v)] for v in zu])  # (distinct z, 3)
    return tuple(vals[inv.ravel(), j].reshape(z.shape) for j in range(3))


# ----------------------------------------------------------------------------- public
def threshold_shear(*, alpha=None, z=None, model=None, system=None):
    r"""Threshold shear rate :math:`a_{th} = [\tfrac32 z (1+z)^2]^{1/2}` (γ = 0, uniform shear flow).

    Args:
        alpha: restitution coefficient in (0, 1] (converted by ``model``), or
        z: ζ/ν >= 0 directly (exactly one of the two).
        model: ``"gk"`` (default), ``"viscosity"`` or a model object.
        system: a :class:`~jaxcouette.System` in place of the three (keywords given as well must
            equal its values; :func:`jaxcouette.system.resolve`).

    Returns:
        Array of the shape of alpha/z; NaN for invalid values under ``jit``.
    """
    alpha, z, model = resolve(system, "threshold_shear", alpha=alpha, z=z, model=model).values()
    zz = resolve_z(alpha, z, model, check=is_concrete(alpha, z))
    return jnp.sqrt(threshold_a2(zz))


def threshold_slope(*, alpha=None, z=None, model=None, rule="default", system=None):
    r""":math:`S_{th} = d(a^2)/d\gamma` at γ = 0 (= 5 at z = 0; docs/theory.md §5.3); arguments as
    :func:`threshold_shear`, ``rule`` the quadrature level."""
    alpha, z, model = resolve(system, "threshold_slope", alpha=alpha, z=z, model=model).values()
    cache.configure()
    zz = resolve_z(alpha, z, model, check=is_concrete(alpha, z))
    return slope_at_threshold(zz, get_rule(rule))


def critical_point(*, alpha=None, z=None, model=None, rule="default", system=None):
    r"""Threshold and critical point of the principal-value branch (docs/theory.md §6) as a
    :class:`CriticalPoint`.

    :math:`\gamma_c` is the first local minimum of :math:`a^2(\gamma)` for γ < 0; if :math:`a^2`
    reaches zero first (z < z* ≈ 0.0721), :math:`\gamma_c = \gamma_0` (the zero) and :math:`a_c = 0`.
    For z = 0 there is no γ < 0 branch: (0, 0). ``gamma_c`` and ``a_c`` are differentiable in
    alpha/z (implicit rules of the module docstring). Arguments (``system`` too) as :func:`threshold_shear`.
    """
    alpha, z, model = resolve(system, "critical_point", alpha=alpha, z=z, model=model).values()
    cache.configure()
    concrete = is_concrete(alpha, z)
    zz = resolve_z(alpha, z, model, check=concrete)
    r = get_rule(rule)
    if concrete:  # the program solve_gas and solve_impurity use too (compiled once); the rest on the host
        gc, a2c, kind = critical_for(zz, r)
        zz = host(zz)
        bad = ~np.isfinite(zz)
        nan = lambda v: np.where(bad, np.nan, v)  # noqa: E731
        res = np.where(bad, int(Result.INVALID_INPUT), int(Result.SUCCESS)).astype(np.int32)
        out = CriticalPoint(z=zz, a_th=np.sqrt(1.5 * zz * (1.0 + zz) ** 2), gamma_c=nan(gc),
                            a_c=nan(np.sqrt(np.maximum(a2c, 0.0))), a2_zero=(kind == 1.0) & ~bad, result=res,
                            converged=res == Result.SUCCESS)
        return CriticalPoint(*(jax.device_put(np.asarray(v)) for v in out))
    gc, a2c, kind = critical_safe(zz, r)
    bad = ~jnp.isfinite(zz)
    nan = lambda v: jnp.where(bad, jnp.nan, v)  # noqa: E731
    result = jnp.where(bad, Result.INVALID_INPUT, Result.SUCCESS).astype(jnp.int32)
    return CriticalPoint(z=zz, a_th=jnp.sqrt(threshold_a2(zz)), gamma_c=nan(gc), a_c=nan(safe_sqrt(a2c)),
                         a2_zero=(kind == 1.0) & ~bad, result=result, converged=result == Result.SUCCESS)
