r"""Discrete operators of the kinetic solver: moments, Maxwellians, drag, walls and the transport sweep
(docs/kinetic.md §2–§3).

State layout ("upwind frame"): ``X[q, σ, i, k, j]`` with q = 0 for g = ∫f dv_z and q = 1 for
h = ∫v_z² f dv_z; σ = 0 for v_y = +vy_k at cell i (cells counted from the lower wall), σ = 1 for
v_y = −vy_k at cell K − 1 − i (counted from the upper wall); j the v_x node. In this frame both
half-ranges stream "away from their wall" with speed |v_y| and one recurrence serves both.

Steady equation of one species (mass m) in cell c, with collision rate λ_c, drag rate ζ_c, drag
centre u_c (u_y = 0) and target Maxwellian (g_M, h_M = θ g_M):

    v_y ∂_y g = λ (g_M − g) + (ζ/2) ∂_v·((v − u) g),
    v_y ∂_y h = λ (h_M − h) + (ζ/2) ∂_v·((v − u) h) − ζ h.

Streaming: finite volumes in y with second-order upwind face values (ĝ_{i+1/2} = (3g_i − g_{i−1})/2,
and ĝ_{1/2} = 2g_0 − g_wall at the first cell from the wall value at the wall face), i.e. the
recurrence c_i a g_i − a(α_i g_{i−1} + β_i g_{i−2}) with a = |v_y|/Δy and
(c, α, β) = (2, 2, 0), (3/2, 5/2, −1), (3/2, 2, −1/2) for i = 0, 1, ≥ 2 (g_{−1} = g_wall).
Drag: the conservative two-point fluxes of :mod:`.grid`, implicit in v_x (a tridiagonal solve per
cell and v_y), lagged in v_y (its weight relative to the streaming diagonal is ≲ ζΔy/Δv_y).
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.lax.linalg import tridiagonal_solve

__all__ = ["Moments", "moments", "spd_solve", "to_sigma", "from_sigma", "cell_sigma", "maxwellian", "drag_coeffs",
           "apply_tridiag", "wall_emission", "outflow_flux", "sweep", "recurrence"]


class Moments(NamedTuple):
    """Hydrodynamic fields per physical cell (K,): n, u_x, u_y, T (with the species' mass),
    pressure tensor P_xx, P_yy, P_zz, P_xy and heat flux q_x, q_y."""

    n: jnp.ndarray
    ux: jnp.ndarray
    uy: jnp.ndarray
    T: jnp.ndarray
    Pxx: jnp.ndarray
    Pyy: jnp.ndarray
    Pzz: jnp.ndarray
    Pxy: jnp.ndarray
    qx: jnp.ndarray
    qy: jnp.ndarray


def to_sigma(plus, minus):
    """Upwind frame (2, K, ...) from physical-cell arrays of the v_y > 0 and v_y < 0 halves."""
    return jnp.stack([plus, minus[::-1]])


def from_sigma(x):
    """(plus, minus) physical-cell arrays from an upwind-frame array (2, K, ...)."""
    return x[0], x[1][::-1]


def cell_sigma(q):
    """A per-cell array (K, ...) in the upwind frame (2, K, ...)."""
    return jnp.stack([q, q[::-1]])


def _weights(grid):
    return grid.wy[:, None] * grid.wx[None, :]


def moments(X, grid, mass, *, full=True):
    """:class:`Moments` of a state ``X`` (upwind frame) for a species of mass ``mass``
    (``full=False``: only n, u, T; the rest are None)."""
    W = _weights(grid)
    gp, gm = from_sigma(X[0])
    hp, hm = from_sigma(X[1])
    vx = grid.vx[None, None, :]
    vy = grid.vy[None, :, None]
    s, d = gp + gm, gp - gm
    n = jnp.sum(W * s, axis=(-2, -1))
    ux = jnp.sum(W * vx * s, axis=(-2, -1)) / n
    uy = jnp.sum(W * vy * d, axis=(-2, -1)) / n
    hs = jnp.sum(W * (hp + hm), axis=(-2, -1))
    Vx = vx - ux[:, None, None]
    Vyp = vy - uy[:, None, None]
    Vym = -vy - uy[:, None, None]
    Exx = jnp.sum(W * Vx * Vx * s, axis=(-2, -1))
    Eyy = jnp.sum(W * (Vyp * Vyp * gp + Vym * Vym * gm), axis=(-2, -1))
    T = mass * (Exx + Eyy + hs) / (3.0 * n)
    if not full:
        return Moments(n, ux, uy, T, None, None, None, None, None, None)
    Exy = jnp.sum(W * Vx * (Vyp * gp + Vym * gm), axis=(-2, -1))
    c2p = Vx * Vx + Vyp * Vyp
    c2m = Vx * Vx + Vym * Vym
    qx = 0.5 * mass * jnp.sum(W * Vx * (c2p * gp + hp + c2m * gm + hm), axis=(-2, -1))
    qy = 0.5 * mass * jnp.sum(W * (Vyp * (c2p * gp + hp) + Vym * (c2m * gm + hm)), axis=(-2, -1))
    return Moments(n, ux, uy, T, mass * Exx, mass * Eyy, mass * hs, mass * Exy, qx, qy)


def maxwellian(n, ux, uy, theta, grid):
    """Discrete Maxwellian target (g_M, h_M) in the upwind frame, shape (2, 2, K, Nh, Nx), with
    density n, velocity (u_x, u_y) and variance θ = T/m (per cell, (K,)).

    The Gaussian G = G_x(v_x) G_y(v_y) is corrected by a quadratic factor
    c0 + c_x V_x + c_y V_y + c_2 |V|² (a 4×4 solve per cell, from separable 1-d moments) so that its
    discrete density, momentum and in-plane energy equal n, n u and 2nθ exactly; h_M = θ g_M.
    Relaxation towards it therefore conserves mass, momentum and energy to rounding (the
    correction is of the size of the quadrature error, ~1e-8 or less on a grid that resolves the
    Maxwellian)."""
    th = theta[:, None]
    Vx = grid.vx[None, :] - ux[:, None]  # (K, Nx)
    Gx = jnp.exp(-Vx * Vx / (2.0 * th))
    sgn = jnp.array([1.0, -1.0])[:, None, None]
    Vy = sgn * grid.vy[None, None, :] - uy[None, :, None]  # (2, K, Nh)
    Gy = jnp.exp(-Vy * Vy / (2.0 * th[None]))
    px = jnp.stack([Vx ** p for p in range(5)])  # (5, K, Nx)
    py = jnp.stack([Vy ** p for p in range(5)])  # (5, 2, K, Nh)
    ax = jnp.einsum("j,kj,pkj->kp", grid.wx, Gx, px)
    ay = jnp.einsum("j,skj,pskj->kp", grid.wy, Gy, py)
    a = lambda p, q: ax[:, p] * ay[:, q]  # noqa: E731
    M = jnp.stack([
        jnp.stack([a(0, 0), a(1, 0), a(0, 1), a(2, 0) + a(0, 2)], -1),
        jnp.stack([a(1, 0), a(2, 0), a(1, 1), a(3, 0) + a(1, 2)], -1),
        jnp.stack([a(0, 1), a(1, 1), a(0, 2), a(2, 1) + a(0, 3)], -1),
        jnp.stack([a(2, 0) + a(0, 2), a(3, 0) + a(1, 2), a(2, 1) + a(0, 3), a(4, 0) + 2 * a(2, 2) + a(0, 4)], -1),
    ], -2)
    t = jnp.stack([n, jnp.zeros_like(n), jnp.zeros_like(n), 2.0 * n * theta], axis=-1)
    c = spd_solve(M, t)  # (K, 4)
    Ax = Gx * (c[:, 0:1] + c[:, 1:2] * Vx + c[:, 3:4] * Vx * Vx)  # (K, Nx)
    By = Gy * (c[None, :, 2:3] * Vy + c[None, :, 3:4] * Vy * Vy)  # (2, K, Nh)
    g = Gy[..., None] * Ax[None, :, None, :] + By[..., None] * Gx[None, :, None, :]  # (2, K, Nh, Nx)
    g = to_sigma(g[0], g[1])
    return jnp.stack([g, cell_sigma(theta)[:, :, None, None] * g])


def spd_solve(A, b):
    """Solve A x = b for small symmetric positive-definite A (..., n, n) by unrolled Gaussian
    elimination without pivoting (stable for SPD matrices; cheaper to compile than an LU call)."""
    n = A.shape[-1]
    A = [[A[..., i, j] for j in range(n)] for i in range(n)]
    b = [b[..., i] for i in range(n)]
    for k in range(n):
        inv = 1.0 / A[k][k]
        for i in range(k + 1, n):
            f = A[i][k] * inv
            for j in range(k + 1, n):
                A[i][j] = A[i][j] - f * A[k][j]
            b[i] = b[i] - f * b[k]
    x = [None] * n
    for i in range(n - 1, -1, -1):
        acc = b[i]
        for j in range(i + 1, n):
            acc = acc - A[i][j] * x[j]
        x[i] = acc / A[i][i]
    return jnp.stack(x, -1)


def drag_coeffs(V, fv):
    """Tridiagonal coefficients (sub, diag, sup) along the last axis of the drag operator
    D g ≈ ∂_v(V g) for nodal relative velocities ``V`` (..., n) and :class:`~.grid.FV` ``fv``."""
    zero = jnp.zeros_like(V[..., :1])
    V_next = jnp.concatenate([V[..., 1:], zero], -1)
    V_prev = jnp.concatenate([zero, V[..., :-1]], -1)
    A_next = jnp.concatenate([fv.A[1:], fv.A[:1] * 0], -1)
    B_prev = jnp.concatenate([fv.B[:1] * 0, fv.B[:-1]], -1)
    sup = A_next * V_next * fv.inv_dr * fv.inv_w
    sub = -B_prev * V_prev * fv.inv_dl * fv.inv_w
    diag = V * (fv.B * fv.inv_dr - fv.A * fv.inv_dl) * fv.inv_w
    return sub, diag, sup


def apply_tridiag(sub, diag, sup, x, axis=-1):
    """(T x) for a tridiagonal T acting along ``axis`` of ``x``."""
    x = jnp.moveaxis(x, axis, -1)
    zero = jnp.zeros_like(x[..., :1])
    xm = jnp.concatenate([zero, x[..., :-1]], -1)
    xp = jnp.concatenate([x[..., 1:], zero], -1)
    sub, diag, sup = (jnp.moveaxis(c, axis, -1) for c in (sub, diag, sup))
    return jnp.moveaxis(sub * xm + diag * x + sup * xp, -1, axis)


def wall_shape(grid, u_wall, T_wall, mass):
    """Emitted half-range Maxwellian of unit mass flux (Nh, Nx) for a wall at x-velocity u_wall and
    temperature T_wall (v_y pointing into the gas)."""
    W = _weights(grid)
    vx = grid.vx[None, :]
    vy = grid.vy[:, None]
    G = jnp.exp(-mass * ((vx - u_wall) ** 2 + vy * vy) / (2.0 * T_wall))
    return G / jnp.sum(W * vy * G)


def outflow_flux(X, grid):
    """Mass flux leaving the gas through each wall, from the second-order upwind face values of the
    last two cells of each half-range: (lower wall, upper wall)."""
    W = _weights(grid)
    face = 1.5 * X[0, :, -1] - 0.5 * X[0, :, -2]  # (2σ, Nh, Nx): σ=0 leaves at the upper wall
    flux = jnp.sum(W * grid.vy[:, None] * face, axis=(-2, -1))
    return flux[1], flux[0]


def wall_emission(X, grid, shapes, T_walls, mass):
    """Wall emission (g_w, h_w) of the two walls in the upwind frame (2, 2, Nh, Nx): each wall
    re-emits exactly the mass flux that leaves through it (diffuse walls, zero net flux)."""
    lo, hi = outflow_flux(X, grid)
    g = jnp.stack([lo * shapes[0], hi * shapes[1]])
    th = jnp.stack([T_walls[0], T_walls[1]]) / mass
    return jnp.stack([g, th[:, None, None] * g])


def recurrence(K, dtype=float):
    """(c, α, β) of the second-order upwind recurrence for K cells (see the module docstring)."""
    c = jnp.full((K,), 1.5, dtype).at[0].set(2.0)
    al = jnp.full((K,), 2.0, dtype).at[0].set(2.0).at[1].set(2.5)
    be = jnp.full((K,), -0.5, dtype).at[0].set(0.0).at[1].set(-1.0)
    return c, al, be


def sweep(S, lam, zeta, ux, emission, grid, dy):
    """One transport sweep: the steady upwind equations of every cell solved in order from each
    wall, with the sources ``S`` (2, 2, K, Nh, Nx) (relaxation target and lagged v_y drag), the
    diagonal rates ``lam`` (2, 2, K) (λ for g, λ + ζ for h), the drag rate ``zeta`` (2, K) and drag
    centre ``ux`` (2, K) in the upwind frame, and the wall emission (2, 2, Nh, Nx).

    Returns the new state (2, 2, K, Nh, Nx)."""
    K = S.shape[2]
    a = grid.vy / dy  # (Nh,)
    Vx = grid.vx[None, None, :] - ux[:, :, None]  # (2σ, K, Nx)
    sub, dg, sup = drag_coeffs(Vx, grid.fx)
    c, al, be = recurrence(K, S.dtype)
    half = 0.5 * zeta[:, :, None]  # (2σ, K, 1)
    xs = (jnp.moveaxis(S, 2, 0), jnp.moveaxis(lam, 2, 0), jnp.moveaxis(-half * sub, 1, 0),
          jnp.moveaxis(-half * dg, 1, 0), jnp.moveaxis(-half * sup, 1, 0), c, al, be)

    def step(carry, x):
        p1, p2 = carry
        S_i, lam_i, dl, dd, du, c_i, al_i, be_i = x
        rhs = S_i + a[:, None] * (al_i * p1 + be_i * p2)
        d = c_i * a[:, None] + lam_i[:, :, None, None] + dd[None, :, None, :]
        shape = d.shape
        dl_ = jnp.broadcast_to(dl[None, :, None, :], shape)
        du_ = jnp.broadcast_to(du[None, :, None, :], shape)
        x_i = tridiagonal_solve(dl_, d, du_, rhs[..., None])[..., 0]
        return (x_i, p1), x_i

    _, ys = jax.lax.scan(step, (emission, emission), xs)
    return jnp.moveaxis(ys, 0, 2)
