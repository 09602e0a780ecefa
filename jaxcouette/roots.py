r"""Scalar root finding with implicit-function derivatives.

:func:`newton_bisect` is a safeguarded Newton iteration inside a bracket (a Newton step that
leaves the current bracket, or is not finite, is replaced by bisection), written with
``lax.while_loop`` so it traces, jits and vmaps. It is never differentiated: :func:`implicit_root`
attaches the implicit-function rule

.. math::  f(x^*(p), p) = 0 \;\Rightarrow\; dx^* = -\,\partial_p f \cdot dp \,/\, \partial_x f ,

through ``jax.custom_jvp``. The rule is itself differentiable, so derivatives of any order (and
reverse mode, by JAX's linearise-and-transpose of the JVP) are exact to root tolerance.
"""
from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

__all__ = ["newton_bisect", "regula_falsi", "golden_min", "implicit_root"]


def newton_bisect(f, lo, hi, x0, *, max_iter=60, rtol=4e-16, atol=1e-300, ftol=0.0, accept=1e-9,
                  return_iterations=False):
    """Root of the increasing function ``f`` in ``[lo, hi]`` (``f(lo) <= 0 <= f(hi)`` assumed).

    Args:
        f: scalar function ``x -> f(x)`` (JAX-traceable); its derivative is taken by ``jax.jvp``.
        lo, hi: bracket; x0: starting point (clipped into the bracket).
        max_iter: iteration budget (each iteration costs one value + one derivative).
        rtol, atol: stop when the last step (or the bracket) is below ``rtol*|x| + atol``.
        ftol: absolute residual tolerance (scalar or array): ``|f(x)| <= ftol`` means the residual
            is at its rounding level, the final Newton step is taken and the element stops.
        accept: stop after a Newton step ``d`` with ``|d| <= accept*|x|`` that is also at most 1e-3
            of the previous step (convergence is visibly quadratic, so the error left after the
            step is ~``d**2/|x|``: 1e-18 relative for the default); saves the confirming
            iteration of a plain step test. Near a double root (linear convergence) the ratio test
            fails and the step test decides. A step of at most 1e-12 |x| that is the first one
            (started at the root, e.g. a warm start) or no smaller than half the previous one
            (the rounding noise of f) also stops the element: without it a start at the root
            bounces in the noise of f until ``max_iter``.
        return_iterations: also return the number of iterations each element used.

    Works elementwise on arrays (the loop runs until every element has stopped; stopped
    elements are frozen).

    Returns:
        The root estimate (and the iteration counts). Bracket violations are not detected here;
        callers check the residual.
    """
    lo = jnp.asarray(lo, dtype=float)
    hi = jnp.asarray(hi, dtype=float)
    x0 = jnp.clip(jnp.asarray(x0, dtype=float), lo, hi)

    def f_and_df(x):
        return jax.jvp(f, (x,), (jnp.ones_like(x),))

    def cond(state):
        return (state[0] < max_iter) & jnp.any(~state[5])

    def body(state):
        i, x, lo, hi, step, done, its = state
        fx, dfx = f_and_df(x)
        lo = jnp.where(fx < 0, x, lo)
        hi = jnp.where(fx > 0, x, hi)
        d = fx / dfx
        x_newton = x - d
        ok = jnp.isfinite(x_newton) & (x_newton >= lo) & (x_newton <= hi)
        x_new = jnp.where(ok, x_newton, 0.5 * (lo + hi))
        tol = rtol * jnp.abs(x) + atol
        quadratic = ok & (jnp.abs(d) <= accept * jnp.abs(x)) & (jnp.abs(d) <= 1e-3 * jnp.abs(step)) & (i > 0)
        # at the rounding floor: a step of at most 1e-12 |x| that is the first one (the start was
        # the root: a warm start) or did not shrink (rounding noise of f, not convergence)
        floor = ok & (jnp.abs(d) <= 1e-12 * jnp.abs(x) + atol) & ((i == 0) | (jnp.abs(d) >= 0.5 * jnp.abs(step)))
        stop = (fx == 0) | (ok & (jnp.abs(fx) <= ftol)) | quadratic | floor
        stop = stop | ~(jnp.abs(step) > tol) | ~(hi - lo > tol)
        x_out = jnp.where(done, x, jnp.where(fx == 0, x, x_new))
        its = jnp.where(done, its, i + 1)
        step = jnp.where(done, step, x_new - x)
        return i + 1, x_out, lo, hi, step, done | stop, its

    lo, hi, x0 = jnp.broadcast_arrays(lo, hi, x0)
    state = (jnp.asarray(0), x0, lo, hi, jnp.full_like(x0, jnp.inf), jnp.zeros(x0.shape, bool),
             jnp.zeros(x0.shape, jnp.int32))
    out = lax.while_loop(cond, body, state)
    return (out[1], out[6]) if return_iterations else out[1]


def regula_falsi(f, lo, hi, *, max_iter=60, rtol=4e-16, atol=1e-300):
    """Root of the increasing function ``f`` in ``[lo, hi]`` (``f(lo) <= 0 <= f(hi)`` assumed) by
    the Illinois variant of regula falsi: no derivative of ``f``, superlinear (order ≈ 1.44).

    ``f(x) -> (value, aux)``: ``aux`` (an array shaped like x, e.g. another function of x from the
    same evaluation) is carried along for the point returned. The two ends are evaluated in the first two iterations, so ``f`` has one call
    site in the program (one copy of its code). Elementwise on arrays (the loop runs until every
    element has stopped: the bracket or the step below ``rtol*|x| + atol``, or ``f(x) == 0``).

    Returns ``(x, aux)`` at the evaluated point of smallest ``|f|``. Bracket violations are not
    detected here; callers check.
    """
    lo, hi = jnp.broadcast_arrays(jnp.asarray(lo, dtype=float), jnp.asarray(hi, dtype=float))
    aux0 = jnp.zeros_like(lo)
    inf = jnp.full_like(lo, jnp.inf)

    def cond(s):
        return (s["i"] < max_iter + 2) & jnp.any(~s["done"])

    def body(s):
        i = s["i"]
        x = jnp.where(i == 0, s["lo"], jnp.where(i == 1, s["hi"], s["x"]))
        fx, ax = f(x)
        first, second, later = i == 0, i == 1, i >= 2
        flo = jnp.where(first, fx, s["flo"])
        fhi = jnp.where(second, fx, s["fhi"])
        lo, hi, side = s["lo"], s["hi"], s["side"]
        below, above = later & (fx < 0), later & (fx > 0)
        # Illinois: halve the value at the end that stays twice in a row
        fhi = jnp.where(below & (side < 0), 0.5 * fhi, fhi)
        flo = jnp.where(above & (side > 0), 0.5 * flo, flo)
        lo, flo = jnp.where(below, x, lo), jnp.where(below, fx, flo)
        hi, fhi = jnp.where(above, x, hi), jnp.where(above, fx, fhi)
        side = jnp.where(below, -1, jnp.where(above, 1, side))
        better = jnp.abs(fx) < s["best_f"]
        best_x = jnp.where(better, x, s["best_x"])
        best_aux = jnp.where(better, ax, s["best_aux"])
        best_f = jnp.where(better, jnp.abs(fx), s["best_f"])
        den = fhi - flo
        nxt = jnp.where(den != 0, (lo * fhi - hi * flo) / jnp.where(den != 0, den, 1.0), 0.5 * (lo + hi))
        nxt = jnp.where(jnp.isfinite(nxt) & (nxt > lo) & (nxt < hi), nxt, 0.5 * (lo + hi))
        tol = rtol * jnp.abs(best_x) + atol
        stop = later & ((fx == 0) | ~(hi - lo > tol) | ~(jnp.abs(nxt - x) > tol))
        keep = s["done"]
        sel = lambda new, old: jnp.where(keep, old, new)  # noqa: E731
        return dict(i=i + 1, lo=sel(lo, s["lo"]), hi=sel(hi, s["hi"]), flo=sel(flo, s["flo"]), fhi=sel(fhi, s["fhi"]),
                    side=sel(side, s["side"]), x=sel(nxt, s["x"]), best_x=sel(best_x, s["best_x"]),
                    best_f=sel(best_f, s["best_f"]),
                    best_aux=sel(best_aux, s["best_aux"]), done=keep | stop)

    s0 = dict(i=jnp.asarray(0), lo=lo, hi=hi, flo=inf, fhi=inf, side=jnp.zeros(lo.shape, jnp.int32),
              x=0.5 * (lo + hi), best_x=0.5 * (lo + hi), best_f=inf, best_aux=aux0, done=jnp.zeros(lo.shape, bool))
    out = lax.while_loop(cond, body, s0)
    return out["best_x"], out["best_aux"]


def golden_min(f, lo, hi, *, iters=64):
    """Minimiser of the unimodal ``f`` on ``[lo, hi]`` by golden-section search (fixed budget).

    Elementwise on arrays; returns ``(x_min, f(x_min))``. ``iters`` golden steps shrink the bracket
    by 0.618**iters (64 steps: 4e-14 of the initial width; at a smooth minimum the attainable
    accuracy in x is ~sqrt(eps) relative, at a kink such as |g| at a zero of g it is ~eps).
    ``f`` is traced twice only (initial pair, loop body), which keeps compiled programs small.
    """
    r = 0.5 * (np.sqrt(5.0) - 1.0)
    lo, hi = jnp.broadcast_arrays(jnp.asarray(lo, dtype=float), jnp.asarray(hi, dtype=float))
    c = hi - r * (hi - lo)
    d = lo + r * (hi - lo)
    fcd = f(jnp.stack([c, d], axis=-1))

    def body(_, state):
        lo, hi, c, d, fc, fd = state
        left = fc < fd  # minimum in [lo, d]
        lo_n = jnp.where(left, lo, c)
        hi_n = jnp.where(left, d, hi)
        c_n = jnp.where(left, hi_n - r * (hi_n - lo_n), d)
        d_n = jnp.where(left, c, lo_n + r * (hi_n - lo_n))
        f_new = f(jnp.where(left, c_n, d_n))
        return lo_n, hi_n, c_n, d_n, jnp.where(left, f_new, fd), jnp.where(left, fc, f_new)

    _, _, c, d, fc, fd = lax.fori_loop(0, iters, body, (lo, hi, c, d, fcd[..., 0], fcd[..., 1]))
    left = fc <= fd
    return jnp.where(left, c, d), jnp.where(left, fc, fd)


@functools.partial(jax.custom_jvp, nondiff_argnums=(0, 1))
def implicit_root(residual, solve, params):
    """``x = solve(params)`` with ``residual(x, params) = 0``, differentiated implicitly.

    ``residual`` and ``solve`` must not close over traced values: every array they depend on goes
    through ``params`` (a pytree). ``x`` is a scalar (or an array of independent scalars when
    ``residual`` acts elementwise).
    """
    return solve(params)


@implicit_root.defjvp
def _implicit_root_jvp(residual, solve, primals, tangents):
    (params,), (dparams,) = primals, tangents
    x = implicit_root(residual, solve, params)
    fx = jax.jvp(lambda x_: residual(x_, params), (x,), (jnp.ones_like(x),))[1]
    fp = jax.jvp(lambda p_: residual(x, p_), (params,), (dparams,))[1]
    return x, -fp / fx
