r"""The optimiser: one compiled Levenberg–Marquardt minimisation of χ² for many members at once
(module docstring of :mod:`jaxcouette.fit`).

A *member* is one minimisation: a dataset of a batch, or one trial of a profile-interval search
(a fit with one slot fixed). :func:`fit_program` minimises every active member of ``prob`` (leading
axis B) in one ``lax.while_loop``; nothing is ``vmap``-ped (see :mod:`jaxcouette.fit.likelihood`).
Each iteration evaluates the residuals and their Jacobian of the members that are still running,
``chunk`` members at a time, the running ones gathered to the front and chunks of finished members
skipped (``lax.cond``): a member that has converged stops costing work, so a batch pays for the sum of
its members' iterations, not for B times the slowest.

:func:`levenberg_marquardt` is the only place that knows the iteration: ``evaluate(q, w, active) ->
(r, J, aux, w')`` gives residuals (B, m), their Jacobian (B, m, F) along the member's F fitted
directions, by-products and the next warm start w' of the root solves. Which parameters are free,
bounds, fixed values, tolerances, the errors-in-a method, the model error of the reweighting passes
and which members are active are all data of the program: one program per data kind, number of
fitted directions, point bucket and member bucket serves every fit, its reweighting passes and all
the trials of its profile intervals (:mod:`jaxcouette.fit.intervals`).
"""
from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import optax

from ..programs import stored_jit
from .likelihood import ambiguity, dtheta_dq, foot_and_roots, physical, residuals_given, theta_from_q

__all__ = ["levenberg_marquardt", "evaluate", "fit_core", "fit_program"]


def _gn_step(r, J, lam, free):
    """(B,) Levenberg–Marquardt steps in the fitted directions: r (B, m), J (B, m, F)."""
    g = jnp.einsum("bm,bmf->bf", r, J)
    H = jnp.einsum("bmf,bmg->bfg", J, J)
    dg = jnp.diagonal(H, axis1=-2, axis2=-1)
    eps = 1e-14 * jnp.maximum(jnp.max(dg, axis=-1, keepdims=True), 1e-300)
    A = H + jnp.vectorize(jnp.diag, signature="(f)->(f,f)")(lam[:, None] * dg + eps + jnp.where(free, 0.0, 1.0))
    return -jnp.linalg.solve(A, g[..., None])[..., 0], g


def _sel(mask, new, old):
    """``new`` where the (B,) ``mask`` holds, else ``old`` (any pytree with leading axis B)."""
    def one(a, b):
        m = jnp.reshape(mask, mask.shape + (1,) * (a.ndim - 1))
        return jnp.where(m, a, b)
    return jax.tree_util.tree_map(one, new, old)


def levenberg_marquardt(evaluate_fn, q0, w0, aux0, n_res, prob):
    """Minimise Σ r(q)² from ``q0`` (B, P) for every active member (the pure ``lax.while_loop``
    of the module docstring).

    ``evaluate_fn(q, w, active)`` returns (r (B, m), J (B, m, F), aux, w'); ``w0`` is the first warm
    start, ``aux0`` a zero pytree shaped like ``aux``. Settings from ``prob`` (per member): ``dirs``
    (B, P, F) the fitted directions in q, ``adam_steps``, ``lr``, ``xtol``, ``ftol``, ``maxiter``,
    ``active``. Up to ``adam_steps`` optax Adam steps on χ², accepted while they lower it, then
    Levenberg–Marquardt; a trial with non-finite residuals is rejected like one that raises χ². The
    initial point is the first trial (loss +inf before it). Returns the final state (dict).
    """
    dirs = prob["dirs"]
    free = jnp.any(dirs != 0, axis=1)  # (B, F): directions that move a slot
    B, F = free.shape
    opt = optax.adam(prob["lr"][0])
    r0, J0 = jnp.zeros((B, n_res)), jnp.zeros((B, n_res, F))
    to_q = lambda d: jnp.einsum("bpf,bf->bp", dirs, d)  # noqa: E731

    def propose(q, r, J, lam, phase, ostate):
        delta, g = _gn_step(r, J, lam, free)
        upd, ostate2 = jax.vmap(opt.update)(2.0 * to_q(g), ostate, q)
        use_adam = phase == 0
        trial = jnp.where(use_adam[:, None], q + jnp.where(jnp.any(dirs != 0, axis=2), upd, 0.0), q + to_q(delta))
        return trial, _sel(use_adam, ostate2, ostate)

    def check(r, J, loss, phase):
        delta, g = _gn_step(r, J, jnp.zeros(B), free)
        dec = -jnp.sum(g * delta, axis=-1)
        small = (jnp.max(jnp.abs(delta), axis=-1) <= prob["xtol"]) | (dec <= prob["ftol"] * loss)
        return (phase == 1) & small & jnp.isfinite(loss)

    active = prob["active"]
    phase0 = jnp.where((prob["adam_steps"] > 0) & jnp.any(free, axis=-1), 0, 1)
    ivec = jnp.zeros(B, jnp.int32)
    fals = jnp.zeros(B, bool)
    state0 = dict(it=ivec, phase=phase0, q=q0, r=r0, J=J0, aux=aux0, w=w0, loss=jnp.full(B, jnp.inf), trial=q0,
                  lam=jnp.full(B, 1e-3), ost=jax.vmap(opt.init)(q0), conv=fals, done=~active, init_finite=fals,
                  init_ok=fals, first_ok=aux0["ok"])

    def body(s):
        run = ~s["done"]
        r, J, aux, w = evaluate_fn(s["trial"], s["w"], run)
        aux_new = aux
        loss = jnp.sum(r**2, axis=-1)
        ok = jnp.isfinite(loss) & jnp.all(jnp.isfinite(J), axis=(1, 2))
        first = s["it"] == 0
        better = ok & (loss <= s["loss"])
        # the warm start follows the accepted point (every trial is a step from it)
        q, r, J, aux, loss, w = _sel(better, (s["trial"], r, J, aux, loss, w),
                                     (s["q"], s["r"], s["J"], s["aux"], s["loss"], s["w"]))
        it = s["it"] + 1
        was_lm = (s["phase"] == 1) & ~first
        lam = jnp.where(was_lm, jnp.where(better, jnp.maximum(s["lam"] / 3.0, 1e-12), s["lam"] * 10.0), s["lam"])
        phase = jnp.where(first, s["phase"], jnp.where(was_lm | ~better | (it > prob["adam_steps"]), 1, 0))
        trial, ost = propose(q, r, J, lam, phase, s["ost"])
        conv = check(r, J, loss, phase)
        init_finite = jnp.where(first, ok, s["init_finite"])
        init_ok = jnp.where(first, jnp.all(aux["ok"], axis=-1), s["init_ok"])
        first_ok = jnp.where(first[:, None], aux_new["ok"], s["first_ok"])  # per point, accepted or not
        done = conv | (it >= prob["maxiter"]) | (lam > 1e12) | (first & ~ok)
        new = dict(it=it, phase=phase, q=q, r=r, J=J, aux=aux, w=w, loss=loss, trial=trial, lam=lam, ost=ost,
                   conv=conv, done=done, init_finite=init_finite, init_ok=init_ok, first_ok=first_ok)
        return _sel(run, new, s)  # finished members are frozen

    return jax.lax.while_loop(lambda s: jnp.any(~s["done"]), body, state0)


def _evaluate_chunk(q, w, pr, st):
    """(r, J, aux, w') of C members: the primal root solves, then the residuals with the roots
    given, pushed forward along the F fitted directions (one jvp per direction)."""
    xi, roots = foot_and_roots(q, w, pr, st)
    r, J, aux = residuals_given(q, xi, roots, pr, st)
    return r, J, aux, roots


def evaluate(q, w, active, prob, st):
    """(r (B, m), J (B, m, F), aux, w') of every member; members not ``active`` are skipped (their
    outputs are zeros and their warm start is kept): the active ones are gathered to the front and
    evaluated ``st.chunk`` at a time, a chunk without active members costs nothing."""
    B = q.shape[0]
    C = min(st.chunk, B)
    if C == B:
        return _evaluate_chunk(q, w, prob, st)
    n_ch = B // C
    order = jnp.argsort(~active, stable=True)  # active members first
    back = jnp.argsort(order)
    take = lambda v: v[order].reshape((n_ch, C) + v.shape[1:])  # noqa: E731
    xs = jax.tree_util.tree_map(take, (q, w, prob, active))
    y = prob["data"]["y"]
    nb, k = y.shape[1], y.shape[2]
    F = prob["dirs"].shape[2]

    def skip(q_, w_, p_):  # the outputs of _evaluate_chunk, zero (shapes written out: no second trace)
        z = jnp.zeros
        aux = dict(e=z((C, nb, k)), pulls=z((C, nb, k)), xi=z((C, nb)), g=z((C, nb, k)), ok=z((C, nb), bool))
        return z((C, nb * k)), z((C, nb * k, F)), aux, w_

    def one(x):
        q_, w_, p_, act = x
        return jax.lax.cond(jnp.any(act), lambda *a: _evaluate_chunk(*a, st), skip, q_, w_, p_)

    out = jax.lax.map(one, xs)
    return jax.tree_util.tree_map(lambda v: v.reshape((B,) + v.shape[2:])[back], out)


def fit_core(prob, st, minimiser=levenberg_marquardt):
    """Every member's fit (pure, jittable); ``prob`` holds data, settings and the first warm start
    ``warm0`` ((B, 3·nb, k) roots at ξ − h, ξ, ξ + h of the measured a). Returns estimates (slot
    values ``theta``, optimisation variables ``q``), covariances, χ², counters and by-products."""
    dirs = prob["dirs"]
    y = prob["data"]["y"]
    B = y.shape[0]
    zk, zn = jnp.zeros_like(y), jnp.zeros(y.shape[:2])
    aux0 = dict(e=zk, pulls=zk, xi=zn, g=zk, ok=jnp.zeros(y.shape[:2], bool))
    s = minimiser(lambda q, w, act: evaluate(q, w, act, prob, st), prob["q0"], prob["warm0"], aux0,
                  y.shape[1] * y.shape[2], prob)
    free = jnp.any(dirs != 0, axis=1)
    H = jnp.einsum("bmf,bmg->bfg", s["J"], s["J"])
    Hi = jnp.linalg.inv(H + jnp.vectorize(jnp.diag, signature="(f)->(f,f)")(jnp.where(free, 0.0, 1.0)))
    Hi = Hi * (free[:, :, None] & free[:, None, :])
    cov_q = jnp.einsum("bpf,bfg,bqg->bpq", dirs, Hi, dirs)
    D = dtheta_dq(s["q"], prob)
    cov = D[:, :, None] * cov_q * D[:, None, :]
    dg = jnp.diagonal(cov, axis1=-2, axis2=-1)
    slot_free = jnp.any(dirs != 0, axis=2)
    converged = (s["conv"] & jnp.all(jnp.isfinite(cov), axis=(1, 2))
                 & jnp.all(jnp.where(slot_free, dg > 0, True), axis=-1))
    theta = theta_from_q(s["q"], prob)
    # the ambiguity of the γ < 0 points (the reweighting passes' model error) and the convergence of
    # the roots, at the estimate only (one F evaluation, outside the iteration)
    aux = s["aux"]
    amb, tight = ambiguity(aux["xi"], aux["g"], physical(theta, prob, st), st)
    real = jnp.any(prob["data"]["mask"] > 0, axis=-1)
    return dict(q=s["q"], theta=theta, cov=cov, cov_q=cov_q, loss=s["loss"], iterations=s["it"], converged=converged,
                init_ok=s["init_ok"], init_finite=s["init_finite"], first_ok=s["first_ok"], roots=s["w"], amb=amb,
                **dict(aux, ok=aux["ok"] & (tight | ~real)))


@functools.partial(stored_jit, static_argnums=1)
def fit_program(prob, st):
    """The fitting program: :func:`fit_core` on every member of ``prob`` (leading axis)."""
    return fit_core(prob, st)
