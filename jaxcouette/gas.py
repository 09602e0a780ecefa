r"""Exact bulk solution of the nonlinear Couette flow of the granular gas (THEORY §5–§6).

In the scaled coordinate :math:`ds = \nu\,dy` the bulk has :math:`\partial_s u_x = a`,
:math:`(1/2m)\partial_s^2 T = -\gamma`, :math:`p = nT` uniform. The trace condition gives
:math:`a^2` explicitly in terms of :math:`\gamma`:

.. math::

    a^2(\gamma; z) = \frac{3z/(1+z) - 2F_{0,0}(\gamma,z) - F_{1,0}(\gamma,z)}
                          {2/(1+z)^3 + F_{1,2}(\gamma,z)} ,

and the reduced rheology follows with :math:`G_{k,m} = m!/(1+z)^{m+1} + F_{k,m}(\gamma,z)`:

.. math::

    P_{yy}/p = G_{1,0},\; P_{zz}/p = G_{0,0},\; P_{xx}/p = G_{0,0} + a^2G_{1,2},\;
    P_{xy}/p = -aG_{1,1},\; \eta^* = G_{1,1},\; N = (P_{xx}-P_{yy})/p,\; M = (P_{zz}-P_{yy})/p,

    \kappa^* = Q_y/5, \qquad \phi^* = a Q_x/5 \quad (\text{direct integrals, no } 1/\gamma).

All outputs are dimensionless: :math:`a = \nu^{-1}\partial_y u_x`, pressures over :math:`p`,
:math:`\eta^* = \eta\nu/p`, heat-flux coefficients over :math:`\kappa_0 = 5p/(2m\nu)`.

Branches: :math:`a \ge a_{th} = [\tfrac32 z(1+z)^2]^{1/2}` gives :math:`\gamma \ge 0`;
:math:`a_c < a < a_{th}` the principal-value continuation :math:`\gamma \in (\gamma_c, 0)`, where
:math:`\gamma_c` is the first local minimum of :math:`a^2(\gamma)` below 0 (or the first zero
:math:`\gamma_0` of :math:`a^2` when :math:`z < z^* \approx 0.0721`; then :math:`a_c = 0`). Below
:math:`a_c` there is no solution: NaN with ``converged = False``.
"""
from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._config import check_float64, is_concrete
from ._validate import check_finite, check_range
from .basic import gaussian_averages, sigma_kernel
from .ffunctions import f_moments, heat_flux_integrals
from .presets import get_model
from .quadrature import get_rule
from ._batching import bucket_size, bucketed, chunked, lift_to
from .roots import golden_min, implicit_root, newton_bisect

__all__ = [
    "GasSolution",
    "gas_a2",
    "threshold_shear",
    "threshold_slope",
    "critical_point",
    "solve_gas",
    "gas_rheology",
]

# Critical-point scan: geometric grid of gamma in [-G_MAX(z), -G_MIN].
_SCAN_POINTS = 96
_G_MIN = 1e-4
_GOLDEN_ITERS = 48  # golden-section steps: bracket / 1e10
_CRITICAL_NEWTON = 3  # then Newton steps on ∂γ a² = 0 (or a² = 0)


class GasSolution(NamedTuple):
    """Reduced bulk state of the gas (a pytree; every field has the batch shape of ``a``).

    Attributes:
        a: reduced shear rate; z: ζ/ν; gamma: curvature γ(a).
        eta: η* = -P_xy/(p a); Pxx, Pyy, Pzz, Pxy: pressure tensor / p.
        N: (P_xx-P_yy)/p; M: (P_zz-P_yy)/p; kappa: κ*; phi: φ*.
        a_th: threshold (γ = 0); a_c: critical shear rate of the γ < 0 branch.
        ambiguity: |Im P_zz/p| / |F_00| of the principal-value branch (0 for γ >= 0); values
            above a few per cent mean the continuation is not trustworthy (THEORY §6).
        converged: True where a root with |a²(γ) - a²| <= 1e-12 max(1, a²) was found.
    """

    a: jax.Array
    z: jax.Array
    gamma: jax.Array
    eta: jax.Array
    Pxx: jax.Array
    Pyy: jax.Array
    Pzz: jax.Array
    Pxy: jax.Array
    N: jax.Array
    M: jax.Array
    kappa: jax.Array
    phi: jax.Array
    a_th: jax.Array
    a_c: jax.Array
    ambiguity: jax.Array
    converged: jax.Array


# ----------------------------------------------------------------------------- explicit a^2(γ)
def _a2_nodes(z, rule):
    """γ-independent part of :func:`_a2` at ``z``: σ(w_i)² and the weights of F₀₀, F₁₀, F₁₂.

    With x = (1+z)w: F₀₀ = Σ W_i/b (A−1), F₁₀ = Σ W_i/b (Φ₂−1), F₁₂ = Σ W_i x_i²/b³ (Φ₂−1).
    Computed once per root search (only ψ = γσ² changes between Newton iterations).
    """
    x, W = (jnp.asarray(v) for v in get_rule(rule).nodes())
    b = (1.0 + z)[..., None]
    sig2 = sigma_kernel(x / b, z[..., None]) ** 2
    return sig2, W / b, W * x**2 / b**3


def _a2_from_nodes(gamma, z, nodes):
    sig2, w0, w2 = nodes
    Am1, Pm1 = gaussian_averages(gamma[..., None] * sig2, ("Am1", "Phi2m1"))
    F00 = jnp.sum(w0 * Am1, axis=-1)
    F10 = jnp.sum(w0 * Pm1, axis=-1)
    F12 = jnp.sum(w2 * Pm1, axis=-1)
    return (3.0 * z / (1.0 + z) - 2.0 * F00 - F10) / (2.0 / (1.0 + z) ** 3 + F12)


def _a2(gamma, z, rule):
    gamma, z = jnp.broadcast_arrays(jnp.asarray(gamma, dtype=float), jnp.asarray(z, dtype=float))
    return _a2_from_nodes(gamma, z, _a2_nodes(z, rule))


def _threshold_a2(z):
    return 1.5 * z * (1.0 + z) ** 2


def gas_a2(gamma, z, *, rule="default"):
    r"""Explicit :math:`a^2(\gamma; z)` of the trace condition (THEORY §5.2); any real γ, z >= 0."""
    check_float64(gamma, z, names=("gamma", "z"))
    check_finite("gamma", gamma)
    check_range("z", z, 0.0, None)
    g, z = jnp.broadcast_arrays(jnp.asarray(gamma, dtype=float), jnp.asarray(z, dtype=float))
    return _a2(g, z, get_rule(rule))


def threshold_shear(z):
    r"""Threshold shear rate :math:`a_{th} = [\tfrac32 z (1+z)^2]^{1/2}` (γ = 0, uniform shear flow)."""
    check_float64(z, names=("z",))
    check_range("z", z, 0.0, None)
    return jnp.sqrt(_threshold_a2(jnp.asarray(z, dtype=float)))


def threshold_slope(z, *, rule="default"):
    r""":math:`S_{th} = d(a^2)/d\gamma` at γ = 0 (= 5 at z = 0); THEORY §5.3."""
    check_float64(z, names=("z",))
    check_range("z", z, 0.0, None)
    z = jnp.asarray(z, dtype=float)
    return _slope0(z, get_rule(rule))


def _slope0(z, rule):
    return jax.jvp(lambda g: _a2(g, z, rule), (jnp.zeros_like(z),), (jnp.ones_like(z),))[1]


def _slope0_closed(z):
    """THEORY §5.3 closed form of S_th (initial guesses only; z J_22 switched to 24 z below 1e-3)."""
    b, c, d = 1.0 + z, 1.0 + 1.5 * z, 1.0 + 2.0 * z
    J02 = 2.0 / (b * c * d)
    small = z < 1e-3
    zs = jnp.where(small, 1.0, z)
    zJ22 = jnp.where(small, 24.0 * z, 8.0 / zs * (b**-3 - 2.0 * c**-3 + d**-3))
    return b**6 / 4.0 * (10.0 * J02 / b**3 + 9.0 * zJ22 / b)


# ----------------------------------------------------------------------------- critical point
def _critical(z, rule):
    """(γ_c, a_c²) of the γ < 0 branch; γ_c = 0 and a_c² = 0 for z = 0 (no branch)."""
    z = jnp.asarray(z, dtype=float)
    g_max = 0.3 + z**2
    t = jnp.asarray(np.linspace(0.0, 1.0, _SCAN_POINTS))
    grid = -_G_MIN * (g_max[..., None] / _G_MIN) ** t  # (..., K): from -1e-4 down to -g_max
    a2g = _a2(grid, z[..., None], rule)
    a2_prev = jnp.concatenate([_threshold_a2(z)[..., None], a2g[..., :-1]], axis=-1)
    g_prev = jnp.concatenate([jnp.zeros(z.shape + (1,)), grid[..., :-1]], axis=-1)
    rising = a2g > a2_prev  # a² increases as γ decreases past the minimum
    nonpos = a2g <= 0.0
    hit = rising | nonpos
    k = jnp.argmax(hit, axis=-1)
    found = jnp.any(hit, axis=-1)
    take = lambda arr, i: jnp.take_along_axis(arr, i[..., None], axis=-1)[..., 0]
    is_zero = take(nonpos, k)
    # bracket: zero crossing in [grid[k], g_prev[k]]; minimum in [grid[k], grid[k-2]]
    lo = take(grid, k)
    hi_zero = take(g_prev, k)
    hi_min = take(g_prev, jnp.maximum(k - 1, 0))
    hi_min = jnp.where(k >= 2, take(grid, jnp.maximum(k - 2, 0)), hi_min)

    # One golden-section search serves both cases: the minimum of a² (kind "min"), or the zero
    # γ0 of a² as the minimum of |a²| on its sign-change bracket (kind "zero").
    hi = jnp.where(is_zero, hi_zero, hi_min)
    def h(g):
        v = _a2(g, lift_to(z, g), rule)
        return jnp.where(lift_to(is_zero, g), jnp.abs(v), v)

    g_best, h_best = golden_min(h, lo, hi, iters=_GOLDEN_ITERS)
    # Comparing values locates the minimum of a flat function only to ~sqrt(eps) (1e-9 in γ_c):
    # Newton on the stationarity condition ∂γ a² = 0 (kind "min") or on a² = 0 (kind "zero"),
    # started from the golden-section estimate, brings either to rounding level.
    a2_fn = lambda g: _a2(g, z, rule)

    def newton(_, g):
        one = jnp.ones_like(g)
        (v, s), (_, ds) = jax.jvp(lambda x: jax.jvp(a2_fn, (x,), (one,)), (g,), (one,))
        num, den = jnp.where(is_zero, v, s), jnp.where(is_zero, s, ds)
        step = jnp.where(den > 0, num / jnp.where(den > 0, den, 1.0), 0.0)
        return jnp.clip(g - step, lo, hi)

    g_best = jax.lax.fori_loop(0, _CRITICAL_NEWTON, newton, g_best)
    h_best = jnp.where(is_zero, 0.0, a2_fn(g_best))
    gc = jnp.where(found, g_best, -g_max)
    a2c = jnp.where(is_zero | ~found, 0.0, h_best)
    elastic = z == 0
    gc = jnp.where(elastic, 0.0, gc)
    a2c = jnp.where(elastic, 0.0, a2c)
    return gc, jnp.maximum(a2c, 0.0)


def critical_point(z, *, rule="default"):
    r"""Critical point :math:`(\gamma_c, a_c)` of the principal-value branch (THEORY §6).

    :math:`\gamma_c` is the first local minimum of :math:`a^2(\gamma)` for γ < 0; if :math:`a^2`
    reaches zero first (z < z* ≈ 0.0721) :math:`\gamma_c = \gamma_0` (the zero) and :math:`a_c = 0`.
    For z = 0 there is no γ < 0 branch: (0, 0).
    """
    check_float64(z, names=("z",))
    check_range("z", z, 0.0, None)
    if is_concrete(z):  # the program solve_gas and solve_impurity use too (compiled once)
        gc, a2c = critical_for(z, rule)
    else:
        gc, a2c = _critical(jnp.asarray(z, dtype=float), get_rule(rule))
    return gc, jnp.sqrt(a2c)


# ----------------------------------------------------------------------------- γ(a)
# On γ ∈ [0, 10] the slope of a²(γ) is >= 3.2949 for every z in [0, 5] (measured; minimum at
# z = 0, γ = 10), so hi = (a² − a_th²)/3 brackets the root whenever hi <= _SLOPE_SAFE_G and z <= _SLOPE_SAFE_Z.
_SLOPE_SAFE_G = 10.0
_SLOPE_SAFE_Z = 5.0


def _gamma_bracket(a, z, gc, rule):
    """Residual ``f(γ) = a²(γ; z) − a²`` and the Newton inputs ``(lo, hi, x0, ftol)`` of γ(a)."""
    a2 = a**2
    ath2 = _threshold_a2(z)
    upper = a2 >= ath2
    nodes = _a2_nodes(z, rule)
    f = lambda g: _a2_from_nodes(g, z, nodes) - a2
    # upper branch: [0, hi] with hi = (a² − a_th²)/3, which brackets by the slope bound above;
    # otherwise hi is doubled until f(hi) >= 0 (evaluations only for elements that need it).
    hi0 = jnp.maximum((a2 - ath2) / 3.0, 1e-3)
    unsure = upper & ((hi0 > _SLOPE_SAFE_G) | (z > _SLOPE_SAFE_Z))

    def grow(state):
        i, lo, hi, short = state
        short = short & (f(hi) < 0)
        return i + 1, jnp.where(short, hi, lo), jnp.where(short, 2.0 * hi, hi), short

    def need(state):
        return (state[0] < 60) & jnp.any(state[3])

    _, lo_up, hi_up, _ = jax.lax.while_loop(need, grow, (0, jnp.zeros_like(a2), hi0, unsure))
    lo = jnp.where(upper, lo_up, gc)
    hi = jnp.where(upper, hi_up, 0.0)
    x0 = (a2 - ath2) / _slope0_closed(z)
    # residual at rounding level: a² and the F sums are O(max(a², a_th², 1)) with ~1e-16 errors
    ftol = 2e-16 * jnp.maximum(jnp.maximum(a2, ath2), 1.0)
    return f, lo, hi, x0, ftol


def _gamma_solve(params, rule):
    a, z, gc, a2c = params
    f, lo, hi, x0, ftol = _gamma_bracket(a, z, gc, rule)
    g = newton_bisect(f, lo, hi, x0, ftol=ftol)
    exists = (a**2 >= _threshold_a2(z)) | (a**2 >= a2c)
    return jnp.where(exists, g, jnp.nan)


def _gamma_residual(g, params, rule):
    a, z = params[:2]
    return _a2(g, z, rule) - a**2


def gas_rheology(gamma, a, z, *, rule="default"):
    """Reduced rheology of the gas at given (γ, a, z), without imposing the trace condition.

    Returns a dict with eta, Pxx, Pyy, Pzz, Pxy, N, M, kappa, phi, the trace residual
    ``Lambda - 1`` (zero on the solution curve, THEORY §5.2) and ``imag`` (Im P_zz/p of the
    principal-value branch). Unchecked core used by :func:`solve_gas` and by the impurity mapping.
    """
    rule = get_rule(rule)
    F0, F1, imag = f_moments(gamma, z, (0,), (0, 1, 2), rule=rule, imag=True)
    b = 1.0 + z
    F00, F10, F11, F12 = F0[..., 0], F1[..., 0], F1[..., 1], F1[..., 2]
    G00, G10, G11, G12 = 1 / b + F00, 1 / b + F10, 1 / b**2 + F11, 2 / b**3 + F12
    Qy, Qx = heat_flux_integrals(gamma, z, a, rule=rule)
    M = F00 - F10
    return dict(
        eta=G11,
        Pxx=G00 + a**2 * G12,
        Pyy=G10,
        Pzz=G00,
        Pxy=-a * G11,
        N=M + a**2 * G12,
        M=M,
        kappa=Qy / 5.0,
        phi=a * Qx / 5.0,
        F00=F00,
        trace_residual=(2.0 * G00 + G10 + a**2 * G12) / 3.0 - 1.0,
        imag=imag,
    )


def _critical_safe(z, rule):
    """(γ_c, a_c²) at ``z`` inside a trace; invalid z get a placeholder (their solves are NaN).

    It only bounds the bracket of the γ < 0 branch: no derivative flows through it.
    """
    z = jnp.asarray(z, dtype=float)
    ok = (z >= 0) & jnp.isfinite(z)
    return jax.lax.stop_gradient(_critical(jnp.where(ok, z, 0.25), rule))


def critical_for(z, rule):
    """(γ_c, a_c²) for concrete ``z`` (any shape), computed once per distinct value.

    A sweep in a at fixed z, or a grid a × α, then pays for as many critical points as there are
    distinct z — not one per point — and the search compiles once per bucket of distinct values,
    separately from (and shared by) every solve program.
    """
    z = np.asarray(z, dtype=float)
    flat = z.ravel()
    zu, inv = np.unique(flat, return_inverse=True)
    nb = bucket_size(zu.size)
    zp = np.concatenate([zu, np.full(nb - zu.size, zu[-1])])
    gc, a2c = _critical_safe_jit(jnp.asarray(zp), get_rule(rule))
    take = lambda v: jnp.asarray(np.asarray(v)[: zu.size][inv].reshape(z.shape))
    return take(gc), take(a2c)


_critical_safe_jit = jax.jit(_critical_safe, static_argnums=1)


def gas_with_critical(a, z, gc, a2c, rule):
    """Unchecked, traceable gas solve for given (a, z) and critical points (γ_c, a_c²) of z."""
    return chunked(functools.partial(_gas_block, rule=rule), (a, z, gc, a2c))


_solve_gas_given_critical = jax.jit(gas_with_critical, static_argnums=4)


@functools.partial(jax.jit, static_argnums=2)
def _solve_gas_core(a, z, rule):
    """Traced entry: the critical point on the unbroadcast z (a sweep in a at fixed z pays once)."""
    gc, a2c = _critical_safe(z, rule)
    return gas_with_critical(a, z, gc, a2c, rule)


def _gas_block(a, z, gc, a2c, rule):
    """Elementwise gas solve for given (a, z) and the precomputed critical point (γ_c, a_c²)."""
    a_in, z_in = a, z
    valid = (a >= 0) & (z >= 0) & jnp.isfinite(a) & jnp.isfinite(z)
    a = jnp.where(valid, a, jnp.nan)
    z = jnp.where(valid, z, jnp.nan)
    a_safe = jnp.where(valid, a, 1.0)
    z_safe = jnp.where(valid, z, 0.25)
    solve = functools.partial(_gamma_solve, rule=rule)
    residual = functools.partial(_gamma_residual, rule=rule)
    gamma = implicit_root(residual, solve, (a_safe, z_safe, gc, a2c))
    # invalid entries: NaN values *and* NaN derivatives; `poison` is 0 where valid (exact zero
    # value and tangent there) and NaN elsewhere
    poison = jnp.where(valid, 0.0, jnp.nan)
    gamma = jnp.where(valid, gamma, 0.0) + poison * (a_in + z_in)
    g_safe = jnp.where(jnp.isfinite(gamma), gamma, 0.0)
    rh = gas_rheology(g_safe, a_safe, z_safe, rule=rule)
    ok = jnp.isfinite(gamma)
    # trace condition Λ = 1 at the root (|Λ - 1| ~ rounding; 1e-12 leaves room for large a)
    converged = ok & (jnp.abs(rh["trace_residual"]) <= 1e-12 * jnp.maximum(1.0, a_safe**2))
    poison = jnp.where(ok, 0.0, jnp.nan) * gamma  # NaN (value and tangent) where not ok
    nanify = lambda v: jnp.where(ok, v, 0.0) + poison
    F00 = rh["F00"]
    amb = jnp.where(g_safe < 0, rh["imag"] / jnp.abs(jnp.where(F00 == 0, 1.0, F00)), 0.0)
    return GasSolution(
        a=a,
        z=z,
        gamma=gamma,
        eta=nanify(rh["eta"]),
        Pxx=nanify(rh["Pxx"]),
        Pyy=nanify(rh["Pyy"]),
        Pzz=nanify(rh["Pzz"]),
        Pxy=nanify(rh["Pxy"]),
        N=nanify(rh["N"]),
        M=nanify(rh["M"]),
        kappa=nanify(rh["kappa"]),
        phi=nanify(rh["phi"]),
        a_th=jnp.where(valid, jnp.sqrt(_threshold_a2(z_safe)), jnp.nan),
        a_c=jnp.where(valid, jnp.sqrt(a2c), jnp.nan),
        ambiguity=nanify(amb),
        converged=converged,
    )


def resolve_z(alpha, z, model, *, check=True):
    """z from either ``alpha`` (through the preset) or directly.

    With ``check`` (a concrete call with errors='raise') invalid values raise ``ValueError``;
    otherwise they become NaN (the documented NaN policy).
    """
    if (alpha is None) == (z is None):
        raise ValueError("give exactly one of alpha (restitution, in (0, 1]) or z (= zeta/nu >= 0)")
    if z is None:
        check_float64(alpha, names=("alpha",))
        if check:
            check_range("alpha", alpha, 0.0, 1.0, lo_open=True)
        alpha = jnp.asarray(alpha, dtype=float)
        ok = (alpha > 0) & (alpha <= 1)
        return jnp.where(ok, get_model(model).z(alpha), jnp.nan)
    check_float64(z, names=("z",))
    if check:
        check_range("z", z, 0.0, None)
    return jnp.asarray(z, dtype=float)


def solve_gas(a, *, alpha=None, z=None, model="gk", rule="default", errors="raise"):
    r"""Solve the gas: γ(a) and the reduced rheology at shear rate ``a``.

    Args:
        a: reduced shear rate :math:`a = \nu^{-1}\partial_y u_x >= 0` (array-like; broadcasts with
            alpha/z).
        alpha: restitution coefficient in (0, 1] (converted to z by ``model``), or
        z: :math:`\zeta/\nu >= 0` directly (exactly one of alpha, z).
        model: ``"gk"`` (default), ``"viscosity"`` or a model object (see :mod:`jaxcouette.presets`).
        rule: quadrature accuracy (``"fast"``, ``"default"``, ``"precise"``, node count, rule).
        errors: ``"raise"`` (default): a concrete (non-traced) call raises ``ValueError`` for bad
            input and for a < a_c; ``"nan"``: return NaN with ``converged = False`` instead.

    Returns:
        :class:`GasSolution`. γ and every output are differentiable in a, alpha and z with
        implicit-function derivatives (exact to root tolerance, any order).

    NaN policy (under ``jit``/``vmap``/``grad``, where inputs cannot be inspected): invalid inputs
    (alpha outside (0,1], a < 0, z < 0, NaN/inf) and a < a_c give NaN outputs and
    ``converged = False``; nothing hangs (all loops have fixed budgets).
    """
    if errors not in ("raise", "nan"):
        raise ValueError(f"errors must be 'raise' or 'nan', got {errors!r}")
    concrete = is_concrete(a, alpha, z)
    check = concrete and errors == "raise"
    check_float64(a, names=("a",))
    if check:
        check_range("a", a, 0.0, None)
    zz = resolve_z(alpha, z, model, check=check)
    if concrete:
        gc, a2c = critical_for(zz, rule)
        sol = bucketed(_solve_gas_given_critical, (a, zz, gc, a2c), get_rule(rule))
    else:
        sol = _solve_gas_core(a, zz, get_rule(rule))
    if concrete and errors == "raise":
        conv = np.asarray(sol.converged)
        if not np.all(conv):
            i = np.unravel_index(np.argmin(conv), conv.shape) if conv.shape else ()
            av = float(np.asarray(sol.a)[i])
            ac = float(np.asarray(sol.a_c)[i])
            if av < ac:
                raise ValueError(
                    f"no Couette solution: a = {av:.6g} is below the critical shear rate "
                    f"a_c = {ac:.6g} (z = {float(np.asarray(sol.z)[i]):.6g}) of the gamma < 0 branch; "
                    "pass errors='nan' to get NaN instead"
                )
            raise ValueError(f"gamma(a) root finding did not converge at a = {av:.6g}")
    return sol
