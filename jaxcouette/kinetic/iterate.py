r"""Fixed-point iteration for the steady state: Anderson acceleration of the transport sweep, and
its implicit derivatives (docs/kinetic.md §4).

The steady state is the fixed point X = Φ(X; θ) of one sweep Φ (:mod:`.species`). It is found by
Anderson acceleration (type II, window ``m``) inside one ``lax.while_loop``; derivatives do not
differentiate the iterations: :func:`fixed_point` is a ``jax.lax.custom_root`` whose tangent
system (I − ∂_XΦ) ẋ = ∂_θΦ θ̇ is solved by GMRES with ``jax.lax.custom_linear_solve`` (so reverse
mode solves the adjoint system (I − ∂_XΦ)ᵀ λ = x̄, also by GMRES, with the transposed Jacobian of
one sweep).
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

__all__ = ["IterationInfo", "anderson", "fixed_point"]


class IterationInfo(NamedTuple):
    """Convergence record of one steady solve: sweeps used, final relative residual
    max|Φ(X) − X| / max|X|, and whether it met the tolerance."""

    iterations: jnp.ndarray
    residual: jnp.ndarray
    converged: jnp.ndarray


def _norm(x):
    return jnp.max(jnp.abs(x))


def anderson(phi, x0, *, m=8, tol=1e-10, max_iter=2000, regularisation=1e-12, restart_growth=1e3):
    """Anderson-accelerated fixed point of ``phi`` from ``x0`` (any array shape).

    Type-II Anderson mixing with a window of ``m`` differences (mixing parameter 1): with the
    residuals f_k = Φ(x_k) − x_k and the differences ΔF, ΔG of the last m residuals and images,
    x_{k+1} = Φ(x_k) − ΔG γ, γ = argmin |f_k − ΔF γ|₂ (regularised normal equations; the Gram
    matrix ΔFᵀΔF is updated by one column per step, so a step costs one sweep and ~3m·N flops).
    The history is cleared when the residual grows by ``restart_growth`` over the best one (the
    iteration then continues from the image Φ of the best point). Stops when
    max|Φ(x) − x| ≤ tol · max|x|, or after ``max_iter`` sweeps. One evaluation of ``phi`` per
    step and a single call site (one compiled copy of the sweep).

    Returns (x, :class:`IterationInfo`); x is the best iterate."""
    shape = x0.shape
    N = x0.size
    dt = x0.dtype
    x0 = x0.reshape(-1)
    eye = jnp.eye(m, dtype=dt)
    zeros = jnp.zeros((N,), dt)
    init = dict(k=jnp.asarray(0), x=x0, g=zeros, f=zeros, DF=jnp.zeros((m, N), dt), DG=jnp.zeros((m, N), dt),
                G=jnp.zeros((m, m), dt), nh=jnp.asarray(0), pos=jnp.asarray(0), res=jnp.asarray(jnp.inf, dt),
                best_x=x0, best_g=zeros, best_res=jnp.asarray(jnp.inf, dt))

    def cond(s):
        return (s["best_res"] > tol) & (s["k"] < max_iter)

    def body(s):
        x = s["x"]
        g = phi(x.reshape(shape)).reshape(-1)
        f = g - x
        res = _norm(f) / jnp.maximum(_norm(x), 1e-300)
        res = jnp.where(jnp.isfinite(res) & (res >= 0), res, jnp.inf)
        first = s["k"] == 0
        blown = ~first & (res > restart_growth * s["best_res"])
        better = res < s["best_res"]
        best_x = jnp.where(better, x, s["best_x"])
        best_g = jnp.where(better, g, s["best_g"])
        best_res = jnp.where(better, res, s["best_res"])
        # history update with this step's differences (not on the first step)
        pos = s["pos"]
        keep = ~first
        df = f - s["f"]
        DF = jnp.where(keep, s["DF"].at[pos].set(df), s["DF"])
        DG = jnp.where(keep, s["DG"].at[pos].set(g - s["g"]), s["DG"])
        row = DF @ df
        G = jnp.where(keep, s["G"].at[pos, :].set(row).at[:, pos].set(row), s["G"])
        nh = jnp.where(keep, jnp.minimum(s["nh"] + 1, m), s["nh"])
        pos = jnp.where(keep, (pos + 1) % m, pos)
        valid = (jnp.arange(m) < nh).astype(dt)
        Gv = G * valid[:, None] * valid[None, :]
        scale = jnp.maximum(jnp.max(jnp.diag(Gv)), 1e-300)
        A = Gv + (regularisation * scale) * eye + (1.0 - valid)[:, None] * eye * scale
        gam = jnp.linalg.solve(A, (DF @ f) * valid) * valid
        x_next = g - gam @ DG
        # restart: forget the history, continue with one plain sweep from the best point
        x_next = jnp.where(blown, best_g, x_next)
        z = lambda a: jnp.where(blown, jnp.zeros_like(a), a)  # noqa: E731
        return dict(k=s["k"] + 1, x=x_next, g=jnp.where(blown, best_g, g), f=jnp.where(blown, best_g - best_x, f),
                    DF=z(DF), DG=z(DG), G=z(G), nh=jnp.where(blown, 0, nh), pos=jnp.where(blown, 0, pos), res=res,
                    best_x=best_x, best_g=best_g, best_res=best_res)

    s = jax.lax.while_loop(cond, body, init)
    return s["best_x"].reshape(shape), IterationInfo(s["k"], s["best_res"], s["best_res"] <= tol)


def fixed_point(phi, x0, *, m=8, tol=1e-10, max_iter=2000, gmres_tol=1e-10, gmres_restart=40,
                gmres_maxiter=20):
    """The fixed point of ``phi`` (a function of the state only; its parameters closed over) with
    implicit derivatives with respect to everything ``phi`` closes over (see the module).

    Returns (x, :class:`IterationInfo`)."""

    def f(x):
        return phi(x) - x

    def solve(f_, x_init):  # aux as floats: custom_root gives integer aux integer (not float0) tangents
        x, info = anderson(lambda x: f_(x) + x, x_init, m=m, tol=tol, max_iter=max_iter)
        return x, tuple(jnp.asarray(v, x.dtype) for v in info)

    def tangent_solve(g, y):
        def gm(op, b):
            x, _ = jax.scipy.sparse.linalg.gmres(op, b, tol=gmres_tol, atol=0.0, restart=gmres_restart,
                                                 maxiter=gmres_maxiter, solve_method="batched")
            return x

        return jax.lax.custom_linear_solve(g, y, solve=gm, transpose_solve=gm)

    x, aux = jax.lax.custom_root(f, x0, solve, tangent_solve, has_aux=True)
    it, res, ok = (jax.lax.stop_gradient(v) for v in aux)
    return x, IterationInfo(it.astype(jnp.int32), res, ok > 0.5)
