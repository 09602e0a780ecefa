r"""Exact solution for a granular impurity (tracer) in the sheared granular gas (docs/theory.md §7).

With β = ν̄₁₂/ν₂, z₁ = ζ₁₂/ν₂ and τ = T₁₂/T₂ (functions of χ = T₁/T₂ through the collision model),
the impurity equation maps onto the gas problem with

.. math::

    \tilde a = a/\beta, \qquad \tilde z = z_1/\beta, \qquad \tilde\gamma = \tau\gamma/(\mu\beta^2),

and the trace condition becomes an equation for χ:

.. math::

    R(\chi) \equiv \chi/\tau(\chi) - \Lambda(\tilde a, \tilde\gamma, \tilde z) = 0, \qquad
    \Lambda = \tfrac13\,[2G_{0,0} + G_{1,0} + \tilde a^2 G_{1,2}](\tilde\gamma, \tilde z).

Reduced outputs (p₁ = n₁T₁; heat flux normalised by 5p₁/(2m₁ν₂)):

.. math::

    \eta_1^* = \frac{\tau G_{1,1}}{\chi\beta},\quad
    N_1 = \frac{\tau}{\chi}[G_{0,0} + \tilde a^2 G_{1,2} - G_{1,0}],\quad
    M_1 = \frac{\tau}{\chi}[G_{0,0} - G_{1,0}],\quad
    \kappa_1^* = \frac{\tau^2 Q_y}{5\beta\chi},\quad \phi_1^* = \frac{\tau^2 \tilde a Q_x}{5\beta\chi},

all evaluated at (γ̃, z̃, ã). The impurity inherits the gas branch (γ < 0 ⇒ γ̃ < 0). Admissibility:
β + z₁ > 0 (for the "viscosity" preset this excludes χ below the pole χ_pole).
"""
from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import cache
from .programs import stored_jit
from ._batching import bucketed, chunked, host, lift_to
from ._config import is_concrete
from ._validate import check_real, choice
from .critical import critical_for, critical_safe
from .ffunctions import f_moments
from .gas import (GasSolution, gas_block, gas_with_critical, raise_first_failure, rheology_core,
                  solve_gas_given_critical)
from .models import model_laws
from .quadrature import get_rule
from .result import Result
from .roots import implicit_root, newton_bisect
from .system import resolve, with_species_axis

__all__ = ["ImpuritySolution", "solve_impurity", "impurity_residual", "impurity_block", "chi_root", "chi_equation"]

# log-χ search interval [1e-4 min(1, μ), 1e4 max(1, μ)] (χ grows like μ for heavy impurities)
_CHI_SPAN = 1e4


class ImpuritySolution(NamedTuple):
    """Reduced state of the impurity (a pytree).

    Attributes:
        chi: T₁/T₂; beta, z1, tau: the model's laws at chi; a_t, z_t, gamma_t: mapped ã, z̃, γ̃.
        eta1, N1, M1: η₁*, N₁, M₁; Pxx1, Pyy1, Pzz1: P₁ᵢᵢ/p₁; kappa1, phi1: κ₁*, φ₁*.
        gas: the :class:`~jaxcouette.gas.GasSolution` used.
        result: :class:`~jaxcouette.Result` code per point (the gas's code where the gas failed,
            else NO_ADMISSIBLE_CHI, INVALID_INPUT or MAX_ITERATIONS of the χ solve).
        converged: ``result == Result.SUCCESS`` (gas solved and |R(χ)| <= 1e-12 max(1, ã²)).
    """

    chi: jax.Array
    beta: jax.Array
    z1: jax.Array
    tau: jax.Array
    a_t: jax.Array
    z_t: jax.Array
    gamma_t: jax.Array
    eta1: jax.Array
    N1: jax.Array
    M1: jax.Array
    Pxx1: jax.Array
    Pyy1: jax.Array
    Pzz1: jax.Array
    kappa1: jax.Array
    phi1: jax.Array
    gas: GasSolution
    result: jax.Array
    converged: jax.Array


def _mapped(chi, a, gamma, alpha, alpha12, mu, omega, rho, laws):
    beta, z1, tau = laws.rates(chi, rho, alpha=alpha, alpha12=alpha12, mass_ratio=mu, size_ratio=omega)
    return beta, z1, tau, a / beta, z1 / beta, tau * gamma / (mu * beta**2)


def chi_equation(chi, params, laws, rule):
    """The χ equation's residual R(χ) = χ/τ − Λ(ã, γ̃, z̃) (docs/theory.md §7.3) at params =
    (a, γ, α, α12, μ, ω, ρ), elementwise, unchecked (laws: :func:`~jaxcouette.models.model_laws`);
    −inf where β + z₁ <= 0. The function the χ Newton iteration and its implicit derivative use."""
    beta, z1, tau, at, zt, gt = _mapped(chi, *params, laws)
    ok = zt > -1.0 + 1e-12
    zt_s = jnp.where(ok, zt, 0.0)
    F0, F1 = f_moments(gt, zt_s, (0,), (0, 2), rule=rule)
    b = 1.0 + zt_s
    lam = 1.0 / b + (2.0 / 3.0) * at**2 / b**3 + (2.0 * F0[..., 0] + F1[..., 0] + at**2 * F1[..., 1]) / 3.0
    return jnp.where(ok, chi / tau - lam, -jnp.inf)


def impurity_residual(chi, *, a, gamma, alpha=None, alpha12=None, mass_ratio=None, size_ratio=None, model=None,
                      rule="default", system=None):
    r"""The χ equation's residual :math:`R(\chi) = \chi/\tau - \Lambda(\tilde a,\tilde\gamma,\tilde z)`
    at a gas state (a, γ) (docs/theory.md §7.3); −inf where β + z₁ <= 0 (inadmissible). ``alpha12``
    defaults to ``alpha``; inputs broadcast; checked like :func:`solve_impurity`; ``system`` as there
    (several tracers: ``chi``, ``a``, ``gamma`` get the trailing species axis)."""
    kw = resolve(system, "impurity_residual", require=("alpha", "tracers"), alpha=alpha, alpha12=alpha12,
                 mass_ratio=mass_ratio, size_ratio=size_ratio, model=model)
    alpha, alpha12, mass_ratio, size_ratio, model = kw.values()
    chi, a, gamma = with_species_axis(system, chi, a, gamma)
    cache.configure()
    laws, rho = model_laws(model)
    alpha12 = alpha if alpha12 is None else alpha12
    _check_impurity_inputs(is_concrete(chi, a, gamma, alpha, alpha12, mass_ratio, size_ratio), a=a,
                           alpha=alpha, alpha12=alpha12, mass_ratio=mass_ratio, size_ratio=size_ratio)
    check_real("chi", chi, 0.0, None, lo_open=True)
    check_real("gamma", gamma)
    args = jnp.broadcast_arrays(*(jnp.asarray(v, dtype=float)
                                  for v in (chi, a, gamma, alpha, alpha12, mass_ratio, size_ratio, rho)))
    return chi_equation(args[0], tuple(args[1:]), laws, get_rule(rule))


def _check_impurity_inputs(check, **values):
    ranges = {"a": (0.0, None, False), "alpha": (0.0, 1.0, True), "alpha12": (0.0, 1.0, True),
              "mass_ratio": (0.0, None, True), "size_ratio": (0.0, None, True)}
    for name, v in values.items():
        lo, hi, lo_open = ranges[name]
        check_real(name, v, lo, hi, lo_open=lo_open, values=check)


def _chi_bounds(params, laws):
    """log-χ search interval [1e-4 min(1, μ), 1e4 max(1, μ)], raised above the pole β + z₁ = 0."""
    a, gamma, alpha, alpha12, mu, omega, rho = params

    def adm(u):
        beta, z1, _ = laws.rates(jnp.exp(u), rho, alpha=alpha, alpha12=alpha12, mass_ratio=mu, size_ratio=omega)
        return beta + z1

    u_lo0 = jnp.log(_CHI_SPAN**-1 * jnp.minimum(1.0, mu))
    u_hi = jnp.log(_CHI_SPAN * jnp.maximum(1.0, mu))
    pole = adm(u_lo0) <= 0
    # zero-width bracket (immediate stop) when there is no pole
    u_pole = newton_bisect(adm, u_lo0, jnp.where(pole, u_hi, u_lo0), 0.5 * (u_lo0 + u_hi), max_iter=80)
    return jnp.where(pole, u_pole + 1e-4, u_lo0), u_hi


def _first_sign_change(grid, R):
    """Bracket of the first − → + sign change along the last axis, its residuals and a flag."""
    R = jnp.where(jnp.isfinite(R), R, -1.0)  # NaN / pole side counts as "below"
    change = (R[..., :-1] < 0) & (R[..., 1:] >= 0)
    k = jnp.argmax(change, axis=-1)
    take = lambda arr, i: jnp.take_along_axis(arr, i[..., None], axis=-1)[..., 0]
    return take(grid, k), take(grid, k + 1), take(R, k), take(R, k + 1), jnp.any(change, axis=-1)


def _chi_solve(params, laws, rule):
    """Root of R(χ) in log χ.

    1. χ₀ from the F-free equation R₀(χ) = χ/τ − 1/(1+z̃) − (2/3)ã²/(1+z̃)³ (R at γ̃ = 0, exact at
       threshold; a cheap 64-point scan + Newton).
    2. Newton–bisection with ``rule`` on the admissible log-χ interval, started at χ₀.
    """
    a, gamma, alpha, alpha12, mu, omega, rho = params
    u_lo, u_hi = _chi_bounds(params, laws)

    def R0(u):
        chi = jnp.exp(u)
        lifted = (lift_to(p, u) for p in (a, alpha, alpha12, mu, omega, rho))
        beta, z1, tau, at, zt, _ = _mapped(chi, next(lifted), 0.0, *lifted, laws)
        b = 1.0 + zt
        return jnp.where(b > 1e-12, chi / tau - 1.0 / b - (2.0 / 3.0) * at**2 / b**3, -1.0)

    t = jnp.asarray(np.linspace(0.0, 1.0, 64))
    g0 = u_lo[..., None] + (u_hi - u_lo)[..., None] * t
    lo0, hi0, _, _, found0 = _first_sign_change(g0, R0(g0))
    u0 = newton_bisect(R0, lo0, hi0, 0.5 * (lo0 + hi0))
    u0 = jnp.where(found0, u0, 0.0)

    # 2. Newton–bisection with ``rule`` on the whole admissible interval, from χ₀ (R is increasing
    # in log χ: χ/τ grows, Λ falls); no bracket scan: one residual program per iteration. A root
    # at an end of the interval is no root (NO_ADMISSIBLE_CHI).
    f = lambda u: chi_equation(jnp.exp(u), params, laws, rule)  # noqa: E731
    u = newton_bisect(f, u_lo, u_hi, u0)
    found = jnp.isfinite(u) & (u - u_lo > 1e-9) & (u_hi - u > 1e-9)
    return jnp.where(found, jnp.exp(u), jnp.nan)


def _chi_residual(chi, params, laws, rule):
    return chi_equation(chi, params[:7], laws, rule)


def _chi_solve_warm(params, laws, rule):
    """Step 2 of :func:`_chi_solve` from a given χ₀ (``params[7]``; the middle of the admissible
    log-χ interval where it is not finite): the same Newton–bisection, so the same root."""
    p, chi0 = params[:7], params[7]
    u_lo, u_hi = _chi_bounds(p, laws)
    f = lambda u: chi_equation(jnp.exp(u), p, laws, rule)  # noqa: E731
    good = jnp.isfinite(chi0) & (chi0 > 0)
    u = newton_bisect(f, u_lo, u_hi, jnp.where(good, jnp.log(jnp.where(good, chi0, 1.0)), 0.5 * (u_lo + u_hi)))
    found = jnp.isfinite(u) & (u - u_lo > 1e-9) & (u_hi - u > 1e-9)
    return jnp.where(found, jnp.exp(u), jnp.nan)


def _chi_the_given_root(params, laws, rule):
    """The root passed in ``params[7]`` itself (a root found elsewhere, e.g. by the fit's primal
    solves): :func:`impurity_block` with ``given=True`` then only attaches the implicit derivative."""
    return params[7]


def _chi_with_gas(a, alpha, alpha12, mu, omega, gamma, gas_result, rho, laws, rule):
    block = functools.partial(impurity_block, laws=laws, rule=rule)
    return chunked(block, (a, alpha, alpha12, mu, omega, gamma, gas_result, rho))


# concrete calls: the gas program (shared with solve_gas) and then this one, which takes γ as input;
# rho is data, so every preset runs in the same program (models.Laws)
#: the stored program behind :func:`solve_chi` (arguments as :func:`_chi_with_gas`; laws and rule static)
chi_program = stored_jit(_chi_with_gas, static_argnums=(8, 9), name="solve_chi")


@functools.partial(jax.jit, static_argnums=(9, 10))
def _solve_impurity_core(a, alpha, alpha12, mu, omega, gas_z, gc, a2c, rho, laws, rule):
    gas = gas_with_critical(a, gas_z, gc, a2c, rule)
    imp = _chi_with_gas(a, alpha, alpha12, mu, omega, gas.gamma, gas.result, rho, laws, rule)
    return ImpuritySolution(**imp, gas=gas)


def _valid_impurity(alpha12, mu, omega):
    return ((alpha12 > 0) & (alpha12 <= 1) & (mu > 0) & (omega > 0)
            & jnp.isfinite(mu) & jnp.isfinite(omega) & jnp.isfinite(alpha12))


def _safe_params(a, alpha, alpha12, mu, omega, gamma, rho):
    valid = jnp.isfinite(gamma) & _valid_impurity(alpha12, mu, omega)
    safe = lambda v, d: jnp.where(valid, v, d)  # noqa: E731
    return valid, (safe(a, 1.0), safe(gamma, 0.05), safe(alpha, 0.5), safe(alpha12, 0.5), safe(mu, 1.0),
                   safe(omega, 1.0), jnp.broadcast_to(rho, jnp.shape(a)))


def chi_root(a, alpha, alpha12, mu, omega, gamma, rho, chi0=None, *, laws, rule, given=False):
    """χ(a) alone (elementwise, unchecked, traceable) at a given gas state (a, γ), with its
    implicit-function derivative (nested with γ's when γ carries one): the root of
    :func:`solve_impurity`. Newton from ``chi0`` where given and finite; with ``given``, ``chi0`` is
    the root itself (no iteration). NaN (value and tangent) where the inputs are invalid or there is
    no admissible root. ``laws``, ``rho``: :func:`~jaxcouette.models.model_laws`."""
    valid, params = _safe_params(a, alpha, alpha12, mu, omega, gamma, rho)
    how = _chi_solve if chi0 is None else (_chi_the_given_root if given else _chi_solve_warm)
    solve = functools.partial(how, laws=laws, rule=rule)
    residual = functools.partial(_chi_residual, laws=laws, rule=rule)
    chi = implicit_root(residual, solve, params if chi0 is None else params + (jax.lax.stop_gradient(chi0),))
    ok = valid & jnp.isfinite(chi)
    # not ok: NaN values and NaN tangents (poison is exactly 0 where ok)
    poison = jnp.where(ok, 0.0, jnp.nan) * (gamma + alpha12 + mu + omega)
    return jnp.where(ok, chi, 0.0) + poison


def impurity_block(a, alpha, alpha12, mu, omega, gamma, gas_result, rho, chi0=None, *, laws, rule, given=False,
                   heat=None):
    """Elementwise χ solve and impurity rheology at a given gas state (a, γ) (unchecked, traceable;
    returns the fields of :class:`ImpuritySolution` but ``gas`` as a dict).

    ``chi0``: start of the Newton iteration where finite (a warm start); with ``given``
    it is the root itself (no iteration: only the rheology and the implicit derivative, for a
    caller that found the root already). ``laws``, ``rho``: :func:`~jaxcouette.models.model_laws`.
    ``heat``: compute the heat flux (default: only in a cold solve, ``chi0 is None``)."""
    valid_params = _valid_impurity(alpha12, mu, omega)
    chi = chi_root(a, alpha, alpha12, mu, omega, gamma, rho, chi0, laws=laws, rule=rule, given=given)
    _, params = _safe_params(a, alpha, alpha12, mu, omega, gamma, rho)
    ok = jnp.isfinite(chi)
    poison = jnp.where(ok, 0.0, jnp.nan) * (gamma + alpha12 + mu + omega)
    chi_s = jnp.where(ok, chi, 1.0)
    beta, z1, tau, at, zt, gt = _mapped(chi_s, *params, laws)
    zt_s = jnp.where(zt > -2.0 / 3.0, zt, 0.0)
    rh = rheology_core(gt, at, zt_s, rule, heat=(chi0 is None) if heat is None else heat)
    r = tau / chi_s
    # trace condition Λ = Tr(P1)/(3 p1) (τ/χ) = χ/τ at the root, from the same F evaluation
    res = (rh.Pxx + rh.Pyy + rh.Pzz) / 3.0 - chi_s / tau
    tight = jnp.abs(res) <= 1e-12 * jnp.maximum(1.0, at**2)
    own = jnp.where(~valid_params, Result.INVALID_INPUT,
                    jnp.where(~ok, Result.NO_ADMISSIBLE_CHI,
                              jnp.where(tight, Result.SUCCESS, Result.MAX_ITERATIONS)))
    result = jnp.where(gas_result != Result.SUCCESS, gas_result, own).astype(jnp.int32)
    nan = lambda v: jnp.where(ok, v, 0.0) + poison  # noqa: E731
    return dict(
        chi=chi,
        beta=nan(beta),
        z1=nan(z1),
        tau=nan(tau),
        a_t=nan(at),
        z_t=nan(zt),
        gamma_t=nan(gt),
        eta1=nan(r * rh.eta / beta),
        N1=nan(r * rh.N),
        M1=nan(r * rh.M),
        Pxx1=nan(r * rh.Pxx),
        Pyy1=nan(r * rh.Pyy),
        Pzz1=nan(r * rh.Pzz),
        kappa1=nan(tau * r * rh.kappa / beta),
        phi1=nan(tau * r * rh.phi / beta),
        result=result,
        converged=result == Result.SUCCESS,
    )


def solve_impurity(
    a,
    *,
    alpha=None,
    alpha12=None,
    mass_ratio=None,
    size_ratio=None,
    model=None,
    rule="default",
    errors="raise",
    system=None,
):
    r"""Solve the impurity: temperature ratio χ(a) and the impurity rheology.

    Args:
        a: reduced shear rate of the gas (>= 0; broadcasts with the other arguments).
        alpha: gas–gas restitution α in (0, 1].
        alpha12: impurity–gas restitution α₁₂ in (0, 1] (default: alpha).
        mass_ratio: μ = m₁/m₂ > 0 (required).
        size_ratio: ω = d₁/d₂ > 0 (default 1).
        model: ``"gk"`` (default), ``"viscosity"``, a :class:`~jaxcouette.models.CollisionModel`
            or a :class:`~jaxcouette.models.CustomModel` with your own laws β(χ), z₁(χ), τ(χ).
        rule: quadrature accuracy; errors: ``"raise"`` or ``"nan"`` as in :func:`solve_gas`.
        system: a :class:`~jaxcouette.System` with tracer species in place of ``alpha``,
            ``alpha12``, ``mass_ratio``, ``size_ratio``, ``model`` (keywords given as well must
            equal its values, :func:`jaxcouette.system.resolve`). Its shape rule: a scalar tracer
            gives fields of ``a``'s shape; several tracers ``a.shape + (n_tracers,)`` (one column per
            species).

    Returns:
        :class:`ImpuritySolution` (with the gas state in ``.gas``). χ and every output are
        differentiable in a, alpha, alpha12, mass_ratio and size_ratio (implicit-function rule
        nested with the γ(a) root: exact to root tolerance, any order); works under jit/vmap.

    NaN policy under ``jit``/``vmap``: invalid parameters (INVALID_INPUT), a < a_c
    (BELOW_CRITICAL) or no admissible root (NO_ADMISSIBLE_CHI) give NaN and the ``result`` code;
    a concrete call with ``errors="raise"`` raises ``ValueError`` naming the first such point.
    """
    choice("errors", errors, ("raise", "nan"))
    kw = resolve(system, "solve_impurity", require=("alpha", "tracers"), alpha=alpha, alpha12=alpha12,
                 mass_ratio=mass_ratio, size_ratio=size_ratio, model=model)
    alpha, alpha12, mass_ratio, size_ratio, model = kw.values()
    a = with_species_axis(system, a)
    cache.configure()
    laws, rho = model_laws(model)
    alpha12 = alpha if alpha12 is None else alpha12
    concrete = is_concrete(a, alpha, alpha12, mass_ratio, size_ratio)
    check = concrete and errors == "raise"
    _check_impurity_inputs(check, a=a, alpha=alpha, alpha12=alpha12, mass_ratio=mass_ratio, size_ratio=size_ratio)
    xp = np if concrete else jnp
    alpha_a = xp.asarray(alpha, dtype=float)
    ok = (alpha_a > 0) & (alpha_a <= 1)
    gas_z = xp.where(ok, xp.asarray(laws.z(xp.where(ok, alpha_a, 0.5), rho)), np.nan)
    args = (a, alpha, alpha12, mass_ratio, size_ratio, gas_z)
    r = get_rule(rule)
    if concrete:
        # the gas program is the one solve_gas uses (and the critical point is shared): only the
        # χ program below is specific to the impurity
        args = [host(v) for v in args]
        shape = np.broadcast_shapes(*(v.shape for v in args))
        gc, a2c, _ = critical_for(gas_z, r)
        full = lambda v: np.broadcast_to(v, shape).ravel()  # noqa: E731
        # the gas once per distinct (a, z): several impurities in one gas (a grid a × μ) share it
        pairs, inv = np.unique(np.stack([full(args[0]), full(gas_z)], axis=1), axis=0, return_inverse=True)
        inv = inv.ravel()
        gu, ai = np.unique(full(gas_z), return_index=True)
        idx = np.searchsorted(gu, pairs[:, 1])
        cu = (full(gc)[ai][idx], full(a2c)[ai][idx])
        gas_u = bucketed(solve_gas_given_critical, (pairs[:, 0], pairs[:, 1]) + cu, r)
        gas = jax.tree_util.tree_map(lambda v: jax.device_put(np.asarray(v)[inv].reshape(shape)), gas_u)
        imp = bucketed(chi_program, tuple(args[:5]) + (host(gas.gamma), host(gas.result), rho), laws, r)
        sol = ImpuritySolution(**imp, gas=gas)
    else:
        gc, a2c, _ = critical_safe(gas_z, r)
        sol = _solve_impurity_core(*args, gc, a2c, rho, laws, r)
    if check:
        raise_first_failure(sol.result, sol.gas.a, "the impurity", a_c=sol.gas.a_c, mass_ratio=mass_ratio)
    return sol
