r"""The likelihood: whitened residuals of the data at parameters θ (module docstring of
:mod:`jaxcouette.fit`).

:func:`likelihood` is the one function a user reads and calls: for every point i it solves the
theory g(ξ; θ) (γ and/or χ) at the expansion point ξ_i, forms the linearised residual
:math:`\tilde r_i = y_i - g(\xi_i) - v_i (a_i - \xi_i)` and its covariance
:math:`S_i = C_{yy,i} + \sigma_{a,i}^2 v_i v_i^T - v_i c_{ay,i}^T - c_{ay,i} v_i^T` (+ the model
error of γ < 0 points), and whitens it with the Cholesky factor :math:`S_i = L_i L_i^T`:
:math:`e_i = L_i^{-1}\tilde r_i`, so that :math:`\chi^2 = \sum_i |e_i|^2` for any number k of
observables per point. The optimiser (:mod:`jaxcouette.fit.solve`) minimises exactly this.

Every function here works on a leading *member* axis (the datasets of a batch, or the rows of the
profile-interval searches): ``prob`` holds per-member arrays, the theory is solved for all members'
points at once (the solvers are elementwise), and nothing is ``vmap``-ped — the fitting program
then has no batched control flow (whose tracing cost grows with the nesting of loops).

What the fitting program evaluates per iteration (:func:`foot_and_roots`, :func:`residuals_given`):
the roots γ, χ at ξ − h, ξ, ξ + h by the solvers' Newton iterations continued from the previous
roots (primal only, no derivatives) while the expansion points take their Gauss–Newton steps, then
the residuals at the final ξ *with the roots given*: their derivatives are the implicit-function
rule at those roots (:func:`jaxcouette.gas.gas_block`, :func:`jaxcouette.impurity.impurity_block`
with ``given=True``), a program without loops that forward mode pushes only the fitted directions
through.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from ..critical import critical_safe
from ..gas import gamma_root, rheology_core
from ..impurity import chi_equation, chi_root
from ..models import model_laws
from ..quadrature import get_rule
from ..trace import a2_of_gamma, threshold_a2

__all__ = ["likelihood", "FitStatic", "SLOTS", "FD_STEP", "theta_from_q", "dtheta_dq", "physical",
           "foot_and_roots", "residuals_given", "whitened", "ambiguity"]


class FitStatic(NamedTuple):
    """What a fitting program is compiled for (everything else is data of it).

    Attributes:
        kind: ``"gas"`` (slot: alpha|z) or ``"impurity"`` (slots: alpha|z, alpha12, mass_ratio,
            size_ratio).
        laws: :class:`~jaxcouette.models.Laws` (:data:`~jaxcouette.models.FAMILY` for every preset:
            their rho is data, so one program serves "gk", "viscosity" and any CollisionModel).
        rule: quadrature rule object.
        nfree: number of fitted directions (forward-mode tangents pushed through the residuals).
        chunk: members evaluated together (a chunk whose members are all done is skipped).
    """

    kind: str
    laws: Any
    rule: Any
    nfree: int = 1
    chunk: int = 1


SLOTS = {"gas": ("alpha",), "impurity": ("alpha", "alpha12", "mass_ratio", "size_ratio")}
FD_STEP = 1e-4


def theta_from_q(q, prob):
    """Slot values θ from the optimisation variables q (logistic for bounded slots, exp else)."""
    s = jax.nn.sigmoid(q)
    bounded = prob["lo"] + (prob["hi"] - prob["lo"]) * s
    half = prob["lo"] + jnp.exp(jnp.minimum(q, 700.0))
    th = jnp.where(prob["tkind"] == 0, bounded, half)
    return jnp.where(prob["free"], th, prob["theta_fix"])


def dtheta_dq(q, prob):
    s = jax.nn.sigmoid(q)
    d = jnp.where(prob["tkind"] == 0, (prob["hi"] - prob["lo"]) * s * (1.0 - s), jnp.exp(jnp.minimum(q, 700.0)))
    return jnp.where(prob["free"], d, 0.0)


def physical(th, prob, st):
    """Physical parameters (each (C,)) from the slot values th (C, P): z and, for the impurity,
    α (from z through the preset when slot 0 is z), α12 (= α when tied), μ, ω."""
    zsel = prob["s0_is_z"]
    rho = prob["rho"]
    if st.kind == "gas":
        z = jnp.where(zsel, th[:, 0], st.laws.z(jnp.where(zsel, 0.5, th[:, 0]), rho))
        return dict(z=z)
    alpha = jnp.where(zsel, 1.0 - 2.0 * th[:, 0] / rho, th[:, 0])
    ok = (alpha > 0) & (alpha <= 1)
    z = jnp.where(ok, st.laws.z(jnp.where(ok, alpha, 0.5), rho), jnp.nan)
    return dict(z=z, alpha=alpha, alpha12=jnp.where(prob["tie12"], alpha, th[:, 1]), mu=th[:, 2], omega=th[:, 3])


def _critical(phys, st, x, crit):
    """``(γ_c, a_c², computed)`` of every member for solves at shear rates x (C, m). They only bound
    the Newton bracket on the γ < 0 branch and decide whether a point there has a solution: so they
    get no derivative, and they are computed only when a point lies below a_th (on the γ >= 0 branch
    they are not used) and only once per evaluation (``crit``: the triple of an earlier call at the
    same parameters, reused once computed)."""
    z = jax.lax.stop_gradient(phys["z"])
    need = jnp.any(x**2 < threshold_a2(z)[:, None]) & ~crit[2]
    return jax.lax.cond(need, lambda zz, c: critical_safe(zz, get_rule(st.rule))[:2] + (jnp.asarray(True),),
                        lambda zz, c: c, z, crit)


def _observe(x, phys, crit, prob, st, warm, given):
    """Theory values (C, m, k) at shear rates x (C, m): the roots γ (and χ), NaN where there is none.

    ``warm`` (C, m, k) or None: the roots (γ, and χ for the impurity) of an earlier evaluation at
    nearby shear rates and parameters, from which the Newton iterations continue (None: the solvers'
    own start); with ``given`` they are the roots themselves (no iteration, the implicit derivative
    only). ``crit``: :func:`_critical`.
    """
    rule = get_rule(st.rule)
    col = lambda v: jnp.broadcast_to(v[:, None], x.shape)  # noqa: E731  (C,) -> (C, m)
    z = col(phys["z"])
    gc, a2c = crit
    g0 = None if warm is None else warm[..., 0]
    gamma = gamma_root(x, z, col(gc), col(a2c), g0, rule=rule, given=given)
    if st.kind == "gas":
        return gamma[..., None]
    c0 = None if warm is None else warm[..., 1]
    chi = chi_root(x, col(phys["alpha"]), col(phys["alpha12"]), col(phys["mu"]), col(phys["omega"]), gamma,
                   col(prob["rho"]), c0, laws=st.laws, rule=rule, given=given)
    return jnp.stack([gamma, chi], axis=-1)


def _implicit(residual, root, params, dparams):
    """Tangents (C, m, F) of the root of ``residual(root, params) = 0`` along F directions (the
    parameters' tangents ``dparams``, each broadcasting to (C, m, F)), from one linearisation with
    F + 1 tangents (the root's own direction, then the F directions): the implicit-function rule
    d root = −(∂_p R · dp)/∂_root R."""
    F = dparams[0].shape[-1]
    ones = jnp.ones(root.shape + (1,))
    t_root = jnp.concatenate([ones, jnp.zeros(root.shape + (F,))], -1)
    t_par = [jnp.concatenate([jnp.zeros(root.shape + (1,)), jnp.broadcast_to(d, root.shape + (F,))], -1) for d in dparams]
    dR = jax.vmap(lambda t0, *tp: jax.jvp(residual, (root, tuple(params)), (t0, tuple(tp)))[1],
                  in_axes=-1, out_axes=-1)(t_root, *t_par)
    return -dR[..., 1:] / dR[..., :1]


def _roots_with_tangents(x, q, roots, prob, st):
    """The given roots g3 (C, m, k) at shear rates x (C, m) and their derivatives (C, m, k, F)
    along the F fitted directions ``prob["dirs"]`` of q: the implicit-function theorem at the roots,
    nested (γ's tangent enters χ's), from one linearisation of each equation (a²(γ; z) − a² for the
    gas, :func:`~jaxcouette.impurity.chi_equation` for χ). The same derivatives as the solvers'
    implicit rules (:func:`jaxcouette.roots.implicit_root`) with no iteration in the program."""
    rule = get_rule(st.rule)
    dirs = prob["dirs"]
    F = dirs.shape[-1]
    phys_of = lambda qq: physical(theta_from_q(qq, prob), prob, st)  # noqa: E731
    phys, dphys = jax.vmap(lambda t: jax.jvp(phys_of, (q,), (t,)), in_axes=2, out_axes=(None, -1))(dirs)
    col = lambda v: jnp.broadcast_to(v[:, None], x.shape)  # noqa: E731  (C,) -> (C, m)
    dcol = lambda v: v[:, None, :]  # noqa: E731  (C, F) -> (C, 1, F)
    gamma = roots[..., 0]
    dgamma = _implicit(lambda g, p: a2_of_gamma(g, p[1], rule) - p[0] ** 2, gamma, (x, col(phys["z"])),
                       (jnp.zeros((1, 1, F)), dcol(dphys["z"])))
    if st.kind == "gas":
        return roots, dgamma[..., None, :]
    names = ("alpha", "alpha12", "mu", "omega")
    params = (x, gamma) + tuple(col(phys[k]) for k in names) + (col(prob["rho"]),)
    dparams = (jnp.zeros((1, 1, F)), dgamma) + tuple(dcol(dphys[k]) for k in names) + (jnp.zeros((1, 1, F)),)
    dchi = _implicit(lambda c, p: chi_equation(c, p, st.laws, rule), roots[..., 1], params, dparams)
    return roots, jnp.stack([dgamma, dchi], axis=-2)


def ambiguity(xi, g, phys, st):
    """Gas ambiguity |Im P_zz/p|/|F_00| (C, n) at the expansion points and γ = g[..., 0] there, and
    whether every root there is converged (the trace condition to rounding, finite χ): from one F
    evaluation, once per fit (not in the iteration)."""
    rule = get_rule(st.rule)
    z = jnp.broadcast_to(phys["z"][:, None], xi.shape)
    gamma = g[..., 0]
    fin = jnp.all(jnp.isfinite(g), axis=-1)
    rh = rheology_core(jnp.where(fin, gamma, 0.0), xi, jnp.where(jnp.isfinite(z), z, 0.25), rule, z_nonneg=True,
                       heat=False)
    tight = jnp.abs(rh.trace_residual) <= 1e-12 * jnp.maximum(1.0, xi**2)
    return jnp.where(fin, rh.ambiguity, jnp.nan), fin & tight


def _points3(xi):
    """The 3n shear rates ξ − h, ξ, ξ + h of the slopes (central differences, h = FD_STEP·ξ)."""
    h = FD_STEP * jnp.maximum(xi, 1e-3)
    return jnp.concatenate([xi - h, xi, xi + h], axis=-1)


def _profiled(xi, phys, crit, prob, st, warm, given):
    """Residual pieces linearised about the expansion points ``xi`` (C, n) (module docstring of
    :mod:`jaxcouette.fit`), and the roots at the 3n points ξ − h, ξ, ξ + h."""
    g3 = _observe(_points3(xi), phys, crit, prob, st, warm, given)
    return _linearised(xi, g3, prob) + (g3,)


def _linearised(xi, g3, prob):
    """(g, v·mask, r̃, S) from the theory values g3 at ξ − h, ξ, ξ + h."""
    d = prob["data"]
    n = xi.shape[-1]
    h = FD_STEP * jnp.maximum(xi, 1e-3)
    gm, g, gp = g3[:, :n], g3[:, n:2 * n], g3[:, 2 * n:]
    central = (gp - gm) / (2.0 * h[..., None])
    v = jnp.where(jnp.isfinite(gm), central, (gp - g) / h[..., None])
    m = d["mask"]
    k = m.shape[-1]
    rt = (d["y"] - g - v * (d["a"] - xi)[..., None]) * m
    vm = v * m
    outer = lambda u, w: u[..., :, None] * w[..., None, :]  # noqa: E731
    S = (d["Cyy"] + jnp.eye(k) * d["extra_var"][..., None] + d["a_var"][..., None, None] * outer(vm, vm)
         - outer(vm, d["cay"]) - outer(d["cay"], vm))
    S = jnp.where(outer(m, m) > 0, S, jnp.eye(k))
    return g, vm, rt, S


def _whiten(rt, S):
    """L⁻¹ r̃ with S = L Lᵀ (Cholesky of the per-point k × k covariance, any k)."""
    L = jnp.linalg.cholesky(S)
    return jax.scipy.linalg.solve_triangular(L, rt[..., None], lower=True)[..., 0]


def _foot_target(xi, vm, rt, S, prob):
    """The Gauss–Newton step of the expansion points towards the foot of the profile."""
    d = prob["data"]
    wt = d["a_var"][..., None] * vm - d["cay"] * d["mask"]
    new = d["a"] + jnp.sum(wt * jnp.linalg.solve(S, rt[..., None])[..., 0], axis=-1)
    return jnp.where(jnp.isfinite(new), new, xi)


def _aux(xi, g, rt, S, prob):
    """Whitened residuals and the by-products of an evaluation (``ok``: the roots are finite; padded
    points always)."""
    e = _whiten(rt, S)
    pulls = rt / jnp.sqrt(jnp.diagonal(S, axis1=-2, axis2=-1))
    ok = jnp.all(jnp.isfinite(g), axis=-1) | ~jnp.any(prob["data"]["mask"] > 0, axis=-1)
    return e, dict(e=e, pulls=pulls, xi=xi, g=g, ok=ok)


def foot_and_roots(q, warm, prob, st):
    """Primal part of one evaluation (no derivatives): the expansion points take ``foot_iters``
    Gauss–Newton steps (ξ starts at the measured a; the roots at ξ − h, ξ, ξ + h follow them, each
    solve continuing from the last), then the roots at the final ξ. Returns (ξ (C, n), roots
    (C, 3n, k)); a solve that failed keeps its previous start (the roots stay finite)."""
    phys = physical(theta_from_q(q, prob), prob, st)
    a = prob["data"]["a"]
    steps = prob["foot_iters"]

    def body(i, carry):
        xi, w, _, crit = carry
        crit = _critical(phys, st, _points3(xi), crit)
        g, vm, rt, S, roots = _profiled(xi, phys, crit[:2], prob, st, w, False)
        new = jnp.where((i < steps)[:, None], _foot_target(xi, vm, rt, S, prob), xi)
        return new, jnp.where(jnp.isfinite(roots), roots, w), xi, crit

    zc = jnp.zeros_like(phys["z"])
    crit0 = (zc, zc, jnp.asarray(False))  # not computed yet
    _, roots, xi, _ = jax.lax.fori_loop(0, jnp.max(steps) + 1, body, (a, warm, a, crit0))
    return xi, roots


def residuals_given(q, xi, roots, prob, st):
    """Whitened residuals r (C, n·k), their Jacobian J (C, n·k, F) along the fitted directions and
    the by-products at q, with the expansion points ``xi`` and the roots at ξ − h, ξ, ξ + h given
    (from :func:`foot_and_roots`; ξ held fixed, the envelope theorem): the residuals depend on q only
    through the theory values, whose derivatives are the implicit-function rule at the roots
    (:func:`_roots_with_tangents`), so the program holds no iteration here."""
    g3, dg3 = _roots_with_tangents(_points3(xi), q, roots, prob, st)

    def res(v):
        g, vm, rt, S = _linearised(xi, v, prob)
        e, aux = _aux(xi, g, rt, S, prob)
        return e.reshape(e.shape[0], -1), aux

    r, J, aux = jax.vmap(lambda t: jax.jvp(res, (g3,), (t,), has_aux=True), in_axes=-1,
                         out_axes=(None, -1, None))(dg3)
    return r, J, aux


def whitened(th, prob, st):
    """Whitened residuals (C, n, k) and by-products at slot values ``th`` (C, P) from the solvers'
    own starts: the foot iterations (held fixed for derivatives, the envelope theorem) and the
    evaluation at the final expansion points, differentiable in ``th`` by the solvers' implicit
    rules (the public :func:`likelihood`)."""
    phys = physical(th, prob, st)
    a = prob["data"]["a"]
    crit = critical_safe(jax.lax.stop_gradient(phys["z"]), get_rule(st.rule))[:2]

    def body(_, carry):
        xi, _ = carry
        g, vm, rt, S, _ = _profiled(xi, phys, crit, prob, st, None, False)
        return jax.lax.stop_gradient(_foot_target(xi, vm, rt, S, prob)), _aux(xi, g, rt, S, prob)[1]

    z = jnp.zeros_like(prob["data"]["y"])
    out0 = dict(e=z, pulls=z, xi=a, g=z, ok=jnp.zeros(a.shape, bool))
    _, out = jax.lax.fori_loop(0, prob["foot_iters"] + 1, body, (a, out0))
    return out["e"], out


def likelihood(theta, data, *, model="gk", rule="default", errors_in_a="profile", foot_iterations=2):
    r"""Whitened residuals :math:`e_i = L_i^{-1}\tilde r_i` (shape (n, k)) of ``data`` at ``theta``.

    The fit's objective is :math:`\chi^2 = \sum_{ij} e_{ij}^2` (module docstring of
    :mod:`jaxcouette.fit`; :func:`~jaxcouette.fit.fit_restitution` minimises exactly this, and its
    ``FitResult.residuals`` are these at the estimate, with the γ < 0 model error added).

    Args:
        theta: {name: value} of the physical parameters: ``"alpha"`` or ``"z"``, and with χ data
            ``"alpha12"`` (default: alpha), ``"mass_ratio"``, ``"size_ratio"`` (default: from
            ``data``). Values may be traced: the function is pure in ``theta`` (jit, grad, vmap).
        data: :class:`~jaxcouette.fit.FitData` of one dataset (concrete).
        model, rule: collision model preset and quadrature rule.
        errors_in_a: ``"profile"`` (the true shear rates profiled with ``foot_iterations``
            Gauss–Newton steps) or ``"effective"`` (effective variance at the measured a).

    Returns:
        (n, k) array, k = number of observables (columns in the order γ, χ of those present);
        NaN where the theory has no solution at θ.
    """
    from ..models import CollisionModel, get_model
    from .data import as_data, check_data, observation_arrays

    d = check_data(as_data(data), False)
    kind = "gas" if d["chi"] is None else "impurity"
    obs, y, Cyy, cay, a_var, mask, _, _ = observation_arrays(d, kind, False)
    m = get_model(model)
    laws, rho = model_laws(m)
    th = dict(theta)
    s0_is_z = "z" in th
    if s0_is_z == ("alpha" in th):
        raise ValueError(f"theta needs exactly one of 'alpha' and 'z', got {sorted(th)}")
    slots = [th["z"] if s0_is_z else th["alpha"]]
    if kind == "impurity":
        alpha = (1.0 - 2.0 * th["z"] / m.rho) if s0_is_z else th["alpha"]
        for name in ("mass_ratio", "size_ratio"):
            if name not in th:
                v = d[name]
                if v is None and name == "mass_ratio":
                    raise ValueError("chi data need the mass ratio: data.mass_ratio or theta['mass_ratio']")
                th[name] = 1.0 if v is None else v[0]
        slots += [th.get("alpha12", alpha), th["mass_ratio"], th["size_ratio"]]
    foot = foot_iterations if (errors_in_a == "profile" and (a_var > 0).any()) else 0
    prob = dict(data=dict(a=d["a"], a_var=a_var, y=y, Cyy=Cyy, cay=cay, mask=mask, extra_var=0.0 * y),
                s0_is_z=jnp.asarray([s0_is_z]), tie12=jnp.asarray([False]),
                rho=jnp.asarray([rho if isinstance(m, CollisionModel) else 1.0]), foot_iters=foot)
    th_arr = jnp.stack([jnp.asarray(v, dtype=float) for v in slots])[None]
    e, _ = whitened(th_arr, prob, FitStatic(kind, laws, get_rule(rule)))
    keep = [j for j, o in enumerate(obs) if d[o] is not None]
    return e[0][:, keep]
