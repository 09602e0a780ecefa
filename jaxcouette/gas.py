r"""Exact bulk solution of the nonlinear Couette flow of the granular gas (docs/theory.md §5–§6).

In the scaled coordinate :math:`ds = \nu\,dy` the bulk has :math:`\partial_s u_x = a`,
:math:`(1/2m)\partial_s^2 T = -\gamma`, :math:`p = nT` uniform. The trace condition gives
:math:`a^2` explicitly in terms of :math:`\gamma` (:mod:`jaxcouette.trace`); :func:`solve_gas` inverts
it (safeguarded Newton, implicit-function derivatives), and the reduced rheology follows with
:math:`G_{k,m} = m!/(1+z)^{m+1} + F_{k,m}(\gamma,z)`:

.. math::

    P_{yy}/p = G_{1,0},\; P_{zz}/p = G_{0,0},\; P_{xx}/p = G_{0,0} + a^2G_{1,2},\;
    P_{xy}/p = -aG_{1,1},\; \eta^* = G_{1,1},\; N = (P_{xx}-P_{yy})/p,\; M = (P_{zz}-P_{yy})/p,

    \kappa^* = Q_y/5, \qquad \phi^* = a Q_x/5 \quad (\text{direct integrals, no } 1/\gamma).

All outputs are dimensionless: :math:`a = \nu^{-1}\partial_y u_x`, pressures over :math:`p`,
:math:`\eta^* = \eta\nu/p`, heat-flux coefficients over :math:`\kappa_0 = 5p/(2m\nu)`.

Branches: :math:`a \ge a_{th} = [\tfrac32 z(1+z)^2]^{1/2}` gives :math:`\gamma \ge 0`;
:math:`a_c < a < a_{th}` the principal-value continuation :math:`\gamma \in (\gamma_c, 0)`
(:mod:`jaxcouette.critical`). Below :math:`a_c` there is no solution: NaN with
``result = Result.BELOW_CRITICAL``.
"""
from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import cache
from .programs import register_result, stored_jit
from ._batching import bucketed, chunked
from ._config import is_concrete
from ._validate import check_real, choice
from .critical import critical_for, critical_safe, safe_sqrt
from .ffunctions import node_integrals
from .models import resolve_z
from .quadrature import get_rule
from .result import Result, explain
from .system import resolve
from .roots import implicit_root, newton_bisect
from .trace import a2_from_nodes, a2_nodes, a2_of_gamma, slope_at_threshold_closed, threshold_a2

__all__ = [
    "GasSolution",
    "GasRheology",
    "gas_a2",
    "gas_rheology",
    "solve_gas",
    "gas_block",
    "gamma_root",
]


@register_result
class GasSolution(NamedTuple):
    """Reduced bulk state of the gas (a pytree; every field has the batch shape of ``a``).

    Attributes:
        a: reduced shear rate; z: ζ/ν; gamma: curvature γ(a).
        eta: η* = -P_xy/(p a); Pxx, Pyy, Pzz, Pxy: pressure tensor / p.
        N: (P_xx-P_yy)/p; M: (P_zz-P_yy)/p; kappa: κ*; phi: φ*.
        a_th: threshold (γ = 0); a_c: critical shear rate of the γ < 0 branch.
        ambiguity: |Im P_zz/p| / |F_00| of the principal-value branch (0 for γ >= 0); values
            above a few per cent mean the continuation is not trustworthy (docs/theory.md §6).
        result: :class:`~jaxcouette.Result` code per point (why a point has no solution).
        converged: ``result == Result.SUCCESS`` (a root with |Λ − 1| <= 1e-12 max(1, a²)).

    Every float field is differentiable in a, alpha and z (implicit-function rules; a_c by the
    stationarity condition of the critical point, :mod:`jaxcouette.critical`).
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
    result: jax.Array
    converged: jax.Array


class GasRheology(NamedTuple):
    """Reduced rheology at a given (γ, a, z), without imposing the trace condition.

    Attributes:
        eta, Pxx, Pyy, Pzz, Pxy, N, M, kappa, phi: as in :class:`GasSolution`;
        trace_residual: Λ − 1 = Tr(P)/(3p) − 1 (zero on the solution curve, docs/theory.md §5.2);
        ambiguity: |Im P_zz/p| / |F_00| (0 for γ >= 0).
    """

    eta: jax.Array
    Pxx: jax.Array
    Pyy: jax.Array
    Pzz: jax.Array
    Pxy: jax.Array
    N: jax.Array
    M: jax.Array
    kappa: jax.Array
    phi: jax.Array
    trace_residual: jax.Array
    ambiguity: jax.Array


# ----------------------------------------------------------------------------- rheology
def rheology_core(gamma, a, z, rule, z_nonneg=False, heat=True):
    """:class:`GasRheology` at (γ, a, z) (unchecked, traceable; inputs broadcast). ``z_nonneg``: the
    caller guarantees z >= 0 (the gas), so the heat flux never needs its own nodes. ``heat=False``:
    no heat-flux integrals (``kappa``, ``phi`` NaN; a smaller program for callers that need none)."""
    rule = get_rule(rule)
    gamma, a, z = jnp.broadcast_arrays(*(jnp.asarray(v, dtype=float) for v in (gamma, a, z)))
    ni = node_integrals(gamma, z, rule, (0,), (0, 1, 2), imag=True, heat_a=a if heat else None,  # one node evaluation
                        own_heat_nodes=not z_nonneg)
    F0, F1, imag = ni["F0"], ni["F1"], ni["imag"]
    Qy, Qx = ni["Q"] if heat else (jnp.full_like(gamma, jnp.nan),) * 2
    b = 1.0 + z
    F00, F10, F11, F12 = F0[..., 0], F1[..., 0], F1[..., 1], F1[..., 2]
    G00, G10, G11, G12 = 1 / b + F00, 1 / b + F10, 1 / b**2 + F11, 2 / b**3 + F12
    M = F00 - F10
    amb = jnp.where(gamma < 0, imag / jnp.abs(jnp.where(F00 == 0, 1.0, F00)), 0.0)
    return GasRheology(
        eta=G11,
        Pxx=G00 + a**2 * G12,
        Pyy=G10,
        Pzz=G00,
        Pxy=-a * G11,
        N=M + a**2 * G12,
        M=M,
        kappa=Qy / 5.0,
        phi=a * Qx / 5.0,
        trace_residual=(2.0 * G00 + G10 + a**2 * G12) / 3.0 - 1.0,
        ambiguity=amb,
    )


def gas_rheology(gamma, *, a, alpha=None, z=None, model=None, rule="default", system=None):
    r"""Reduced rheology (:class:`GasRheology`) at a given curvature γ and shear rate a, without
    imposing the trace condition (docs/theory.md §5.1, §5.4); on the solution curve of :func:`solve_gas`
    ``trace_residual`` is zero. ``alpha`` or ``z`` (with ``model``), or ``system``, as in
    :func:`solve_gas`; γ any real, a real. Inputs broadcast; NaN policy under ``jit`` as :func:`solve_gas`.
    """
    alpha, z, model = resolve(system, "gas_rheology", alpha=alpha, z=z, model=model).values()
    cache.configure()
    concrete = is_concrete(gamma, a, alpha, z)
    check_real("gamma", gamma)
    check_real("a", a)
    zz = resolve_z(alpha, z, model, check=concrete)
    return rheology_core(gamma, a, zz, get_rule(rule), z_nonneg=True)


def gas_a2(gamma, *, alpha=None, z=None, model=None, rule="default", system=None):
    r"""Explicit :math:`a^2(\gamma; z)` of the trace condition (docs/theory.md §5.2); any real γ;
    ``alpha`` or ``z`` (with ``model``), or ``system``, as in :func:`solve_gas`."""
    alpha, z, model = resolve(system, "gas_a2", alpha=alpha, z=z, model=model).values()
    cache.configure()
    concrete = is_concrete(gamma, alpha, z)
    check_real("gamma", gamma)
    zz = resolve_z(alpha, z, model, check=concrete)
    return a2_of_gamma(gamma, zz, get_rule(rule))


# ----------------------------------------------------------------------------- γ(a)
# On γ ∈ [0, 10] the slope of a²(γ) is >= 3.2949 for every z in [0, 5] (measured; minimum at
# z = 0, γ = 10), so hi = (a² − a_th²)/3 brackets the root whenever hi <= _SLOPE_SAFE_G and z <= _SLOPE_SAFE_Z.
_SLOPE_SAFE_G = 10.0
_SLOPE_SAFE_Z = 5.0


def gamma_bracket(a, z, gc, rule):
    """Residual ``f(γ) = a²(γ; z) − a²`` and the Newton inputs ``(lo, hi, x0, ftol)`` of γ(a).

    ``gc`` is γ_c of z (the lower end of the bracket on the γ < 0 branch). Used by
    :func:`solve_gas` and by :func:`jaxcouette.diagnostics.gamma_iterations`.
    """
    a2 = a**2
    ath2 = threshold_a2(z)
    upper = a2 >= ath2
    nodes = a2_nodes(z, rule)
    f = lambda g: a2_from_nodes(g, z, nodes) - a2  # noqa: E731
    # upper branch: [0, hi] with hi = (a² − a_th²)/3, which brackets by the slope bound above.
    # Outside that range the bracket is left open (hi = 1e30): a²(γ) is increasing and concave on
    # γ >= 0, so Newton from the linear start below the root climbs to it monotonically and never
    # needs the upper end (no bracket-growing loop: one residual program fewer per solve).
    hi0 = jnp.maximum((a2 - ath2) / 3.0, 1e-3)
    unsure = upper & ((hi0 > _SLOPE_SAFE_G) | (z > _SLOPE_SAFE_Z))
    lo = jnp.where(upper, 0.0, gc)
    hi = jnp.where(upper, jnp.where(unsure, 1e30, hi0), 0.0)
    x0 = (a2 - ath2) / slope_at_threshold_closed(z)
    # residual at rounding level: a² and the F sums are O(max(a², a_th², 1)) with ~1e-16 errors
    ftol = 2e-16 * jnp.maximum(jnp.maximum(a2, ath2), 1.0)
    return f, lo, hi, x0, ftol


def _gamma_solve(params, rule):
    a, z, gc, a2c = params
    f, lo, hi, x0, ftol = gamma_bracket(a, z, gc, rule)
    g = newton_bisect(f, lo, hi, x0, ftol=ftol)
    exists = (a**2 >= threshold_a2(z)) | (a**2 >= a2c)
    return jnp.where(exists, g, jnp.nan)


def _gamma_solve_warm(params, rule):
    """:func:`_gamma_solve` continued from a given γ₀ (``params[4]``; the usual start where it is
    not finite): the same safeguarded Newton in the same bracket, so the same root."""
    a, z, gc, a2c, g0 = params
    f, lo, hi, x0, ftol = gamma_bracket(a, z, gc, rule)
    g = newton_bisect(f, lo, hi, jnp.where(jnp.isfinite(g0), g0, x0), ftol=ftol)
    exists = (a**2 >= threshold_a2(z)) | (a**2 >= a2c)
    return jnp.where(exists, g, jnp.nan)


def _gamma_the_given_root(params, rule):
    """The root passed in ``params[4]`` itself (found elsewhere): :func:`gas_block` with
    ``given=True`` only attaches the implicit derivative and the rheology."""
    return params[4]


def _gamma_residual(g, params, rule):
    a, z = params[:2]
    return a2_of_gamma(g, z, rule) - a**2


def _valid_gas(a, z):
    return (a >= 0) & (z >= 0) & jnp.isfinite(a) & jnp.isfinite(z)


def gamma_root(a, z, gc, a2c, gamma0=None, *, rule, given=False):
    """γ(a; z) alone (elementwise, unchecked, traceable), with its implicit-function derivative in
    (a, z): the root of :func:`solve_gas` for given (a, z) and the critical point (γ_c, a_c²) of z.
    Newton from ``gamma0`` where given and finite (a warm start); with ``given``, ``gamma0`` is
    the root itself (found elsewhere: no iteration, only the implicit derivative). NaN (value and
    tangent) for invalid inputs and where there is no solution (a < a_c)."""
    a_in, z_in = a, z
    valid = _valid_gas(a, z)
    a_safe = jnp.where(valid, a, 1.0)
    z_safe = jnp.where(valid, z, 0.25)
    how = _gamma_solve if gamma0 is None else (_gamma_the_given_root if given else _gamma_solve_warm)
    solve = functools.partial(how, rule=rule)
    residual = functools.partial(_gamma_residual, rule=rule)
    # the critical point only bounds the bracket: its derivative enters a_c below, not γ (nor
    # does the start of the Newton iteration)
    bracket = jax.lax.stop_gradient((gc, a2c) if gamma0 is None else (gc, a2c, gamma0))
    gamma = implicit_root(residual, solve, (a_safe, z_safe) + bracket)
    # invalid entries: NaN values *and* NaN derivatives; `poison` is 0 where valid (exact zero
    # value and tangent there) and NaN elsewhere
    poison = jnp.where(valid, 0.0, jnp.nan)
    return jnp.where(valid, gamma, 0.0) + poison * (a_in + z_in)


def gas_block(a, z, gc, a2c, gamma0=None, *, rule, given=False, heat=None):
    """Elementwise gas solve for given (a, z) and the critical point (γ_c, a_c²) of z (unchecked,
    traceable; a :class:`GasSolution`): :func:`gamma_root` (``gamma0``, ``given`` as there) and the
    rheology. ``heat``: compute the heat flux (default: only in a cold solve, ``gamma0 is None``)."""
    gamma = gamma_root(a, z, gc, a2c, gamma0, rule=rule, given=given)
    valid = _valid_gas(a, z)
    a = jnp.where(valid, a, jnp.nan)
    z = jnp.where(valid, z, jnp.nan)
    a_safe = jnp.where(valid, a, 1.0)
    z_safe = jnp.where(valid, z, 0.25)
    g_safe = jnp.where(jnp.isfinite(gamma), gamma, 0.0)
    rh = rheology_core(g_safe, a_safe, z_safe, rule, z_nonneg=True, heat=(gamma0 is None) if heat is None else heat)
    ok = jnp.isfinite(gamma)
    # trace condition Λ = 1 at the root (|Λ - 1| ~ rounding; 1e-12 leaves room for large a)
    tight = jnp.abs(rh.trace_residual) <= 1e-12 * jnp.maximum(1.0, a_safe**2)
    result = jnp.where(~valid, Result.INVALID_INPUT,
                       jnp.where(~ok, Result.BELOW_CRITICAL,
                                 jnp.where(tight, Result.SUCCESS, Result.MAX_ITERATIONS))).astype(jnp.int32)
    poison = jnp.where(ok, 0.0, jnp.nan) * gamma  # NaN (value and tangent) where not ok
    nanify = lambda v: jnp.where(ok, v, 0.0) + poison  # noqa: E731
    return GasSolution(
        a=a,
        z=z,
        gamma=gamma,
        eta=nanify(rh.eta),
        Pxx=nanify(rh.Pxx),
        Pyy=nanify(rh.Pyy),
        Pzz=nanify(rh.Pzz),
        Pxy=nanify(rh.Pxy),
        N=nanify(rh.N),
        M=nanify(rh.M),
        kappa=nanify(rh.kappa),
        phi=nanify(rh.phi),
        a_th=jnp.where(valid, jnp.sqrt(threshold_a2(z_safe)), jnp.nan),
        a_c=jnp.where(valid, safe_sqrt(a2c), jnp.nan),
        ambiguity=nanify(rh.ambiguity),
        result=result,
        converged=result == Result.SUCCESS,
    )


def gas_with_critical(a, z, gc, a2c, rule):
    """Unchecked, traceable gas solve for given (a, z) and critical points (γ_c, a_c²) of z."""
    return chunked(functools.partial(gas_block, rule=rule), (a, z, gc, a2c))


# the program of every concrete gas solve (solve_gas, and the gas part of solve_impurity)
solve_gas_given_critical = stored_jit(gas_with_critical, static_argnums=4, name="solve_gas")


def solve_gas_traced(a, z, rule):
    """Unchecked gas solve inside a trace: the critical point on the unbroadcast z (a sweep in a
    at fixed z pays for it once)."""
    gc, a2c, _ = critical_safe(z, rule)
    return gas_with_critical(a, z, gc, a2c, rule)


_solve_gas_core = jax.jit(solve_gas_traced, static_argnums=2)


def raise_first_failure(result, a, what, **context):
    """Raise ``ValueError`` for the first point whose ``result`` is not SUCCESS (concrete calls)."""
    res = np.asarray(result)
    if res.size == 0 or np.all(res == Result.SUCCESS):
        return
    i = np.unravel_index(np.argmax(res != Result.SUCCESS), res.shape) if res.shape else ()
    code = Result(int(res[i]))
    av = float(np.broadcast_to(np.asarray(a), res.shape)[i])
    extra = ", ".join(f"{k} = {float(np.broadcast_to(np.asarray(v), res.shape)[i]):.6g}" for k, v in context.items())
    msg = f"{what} has no solution at a = {av:.6g}" + (f" ({extra})" if extra else "") + f": {explain(code)}"
    raise ValueError(msg + f" [result {code.name}]; pass errors='nan' to get NaN and the result codes instead")


def solve_gas(a, *, alpha=None, z=None, model=None, rule="default", errors="raise", system=None):
    r"""Solve the gas: γ(a) and the reduced rheology at shear rate ``a``.

    Args:
        a: reduced shear rate :math:`a = \nu^{-1}\partial_y u_x >= 0` (array-like; broadcasts with
            alpha/z; an empty array gives empty results).
        alpha: restitution coefficient in (0, 1] (converted to z by ``model``), or
        z: :math:`\zeta/\nu >= 0` directly (exactly one of alpha, z).
        model: ``"gk"`` (default), ``"viscosity"`` or a model object (see :mod:`jaxcouette.models`).
        rule: quadrature accuracy (``"fast"``, ``"default"``, ``"precise"``, node count, rule).
        errors: ``"raise"`` (default): a concrete (non-traced) call raises ``ValueError`` for bad
            input and for points without a solution; ``"nan"``: return NaN there, with the reason in
            ``result``.
        system: a :class:`~jaxcouette.System` in place of ``alpha``/``z`` and ``model`` (its gas; its
            tracers are ignored here). A keyword given as well must equal the system's value, else
            ``ValueError`` naming both (:func:`jaxcouette.system.resolve`).

    Returns:
        :class:`GasSolution`. γ and every output are differentiable in a, alpha and z with
        implicit-function derivatives (exact to root tolerance, any order).

    NaN policy (under ``jit``/``vmap``/``grad``, where inputs cannot be inspected): invalid inputs
    (alpha outside (0,1], a < 0, z < 0, NaN/inf) give NaN outputs and ``result = INVALID_INPUT``;
    a < a_c gives NaN and ``BELOW_CRITICAL``; nothing hangs (all loops have fixed budgets).
    """
    choice("errors", errors, ("raise", "nan"))
    alpha, z, model = resolve(system, "solve_gas", alpha=alpha, z=z, model=model).values()
    cache.configure()
    concrete = is_concrete(a, alpha, z)
    check = concrete and errors == "raise"
    check_real("a", a, 0.0, None, values=check)
    zz = resolve_z(alpha, z, model, check=check)
    r = get_rule(rule)
    if concrete:
        gc, a2c, _ = critical_for(zz, r)
        sol = bucketed(solve_gas_given_critical, (a, zz, gc, a2c), r)
    else:
        sol = _solve_gas_core(a, zz, r)
    if check:
        raise_first_failure(sol.result, sol.a, "the gas", a_c=sol.a_c, z=sol.z)
    return sol
