r"""Velocity distribution of the exact bulk solution (gas and impurity), from the characteristics.

Derivation (docs/distribution.md has it in full). In the scaled coordinate :math:`ds = \nu dy` and the
peculiar velocity :math:`V = v - u_x(s)\hat x` the steady reduced equation (docs/theory.md §1.3)

.. math::

    V_y\partial_s g - aV_y\partial_{V_x} g = -(g - f_M) + \tfrac z2\,\partial_V\cdot(Vg)

is first order: :math:`\tfrac{d}{dt}g + (1 - \tfrac{3z}{2})g = f_M` along
:math:`\dot s = V_y`, :math:`\dot V_x = -aV_y - \tfrac z2 V_x`, :math:`\dot V_{y,z} = -\tfrac z2 V_{y,z}`.
Followed backwards for a "time" :math:`w` from :math:`(s, V)` the characteristic has
:math:`V(-w) = e^{zw/2}(V_x + awV_y, V_y, V_z)` and :math:`s(-w) = s - r(w)V_y`,
:math:`r(w) = (2/z)(e^{zw/2}-1) = e^{zw/2}\sigma(w)`. With the bulk profiles
(:math:`T = T_0 - m\gamma s^2`, :math:`nT = p`) and :math:`c = V/(T(s)/m)^{1/2}`, the source seen at
:math:`s(-w)` has temperature :math:`T(s)D` and density :math:`n(s)/D`,

.. math::

    D(w, c_y) = 1 + 2\gamma\hat s\,r c_y - \gamma r^2c_y^2, \qquad
    \hat s = s\,(m/T(s))^{1/2},

and the reduced distribution :math:`\varphi = g\,(T/m)^{3/2}/n` is one integral over :math:`w`:

.. math::

    \varphi(c) = \int_0^{w^*} \frac{dw\; e^{-(1-3z/2)w}}{(2\pi)^{3/2} D^{5/2}}
      \exp\Big(-e^{zw}\,\frac{(c_x + awc_y)^2 + c_y^2 + c_z^2}{2D}\Big).

For γ > 0 the source temperature :math:`T(s)D` vanishes at a finite :math:`w^*(c_y)` (the characteristic
leaves the bulk, whose half-width is :math:`(T_0/m\gamma)^{1/2}`): the integral is cut there, where the
integrand vanishes with all its derivatives. For γ ≤ 0, :math:`w^* = \infty`. Integrating out
:math:`c_z` (and :math:`c_x`) gives the joint (c_x, c_y) density (:math:`e^{-(1-z)w}/(2\pi D^2)`, no
:math:`c_z^2`) and the c_y marginal (:math:`e^{-(1-z/2)w}/((2\pi)^{1/2}D^{3/2})`, only
:math:`e^{zw}c_y^2/(2D)`): one w-integral each.

Gaussian structure (what the moments see). At s = 0, with :math:`\eta` a standard normal triple and w an
Exp(1) variable, :math:`\psi = \gamma\sigma(w)^2`:

.. math::

    c = \frac{e^{-zw/2}}{(1+\psi\eta_y^2)^{1/2}}\,(\eta_x - aw\eta_y,\ \eta_y,\ \eta_z),

so :math:`\langle c_z^2\rangle = \int e^{-(1+z)w}A(\psi)\,dw = G_{0,0}`,
:math:`\langle c_y^2\rangle = G_{1,0}`, :math:`\langle c_xc_y\rangle = -aG_{1,1}`,
:math:`\langle c_x^2\rangle = G_{0,0} + a^2G_{1,2}`: the F functions are the moments of this formal
solution (tests check it by integrating the distribution over c). The c_x and c_z marginals need a second
integral, over :math:`\eta_y` (:math:`\xi = e^{zw/2}c_y` for γ < 0), done here by a sinh-mapped trapezoid
centred on the peak of the integrand; the outer w-integral uses the package's rule (:mod:`.quadrature`).
The single integrals with a cut use a logistic map :math:`w = w_{end}\,\mathrm{expit}(t)`, uniform in t,
that puts :math:`w^*` at :math:`t = \infty` (double-exponential decay there, no loss of geometric convergence).

Large |c| (γ > 0; derived in docs/distribution.md, tested):

.. math::

    \varphi_y(c) \simeq \frac{K(\gamma, z)}{c^2}\,\frac{e^{-c^2/2}}{\sqrt{2\pi}}, \quad
    K = \int_0^\infty e^{-zv/2-\gamma v^2/2}dv = \Big(\frac{\pi}{2\gamma}\Big)^{1/2}
        \mathrm{erfcx}\Big(\frac{z}{2\sqrt{2\gamma}}\Big) \quad (\to 2/z \text{ at } \gamma = 0),

a local Maxwellian tail with a :math:`c^{-2}` prefactor (fewer fast particles than the Maxwellian at the
same temperature). The c_x marginal has steep shoulders inside :math:`|c| < a/\sqrt\gamma` (the flow-velocity
difference across the bulk half-width: particles from the cold dense edge of the bulk; sharp for z = 0). At γ = 0 (uniform shear flow) the c_x marginal instead ends in a wider Gaussian,
:math:`\exp[-c^2/(2v_{max})]`, :math:`v_{max} = \max_w e^{-zw}(1+a^2w^2)` (> 1 whenever a > z).

γ < 0 (a < a_th): :math:`w^* = \infty`, the integral converges for every c, but the source temperature
grows without bound along a characteristic, and every marginal has an algebraic tail

.. math::

    \varphi_i(c) \simeq \frac{\mathrm{Im}(P_{ii}/p)_\pm}{\pi\,|c|^3}\quad(|c|\to\infty),

whose amplitude is the imaginary part of the lateral continuations of §6 (e.g. ``pv_imaginary_part`` for
i = z). Hence: the formal solution has density :math:`1 - \delta`,
:math:`\delta = \int_0^\infty e^{-w}\mathrm{erfc}(\tilde\theta)\,dw` (the functions here divide by it, so
∫φ dc = 1), and its second moments diverge logarithmically. The principal-value continuation is not
a moment of this (or any positive) distribution; it differs from the cut-off moments by terms of the
size of the ambiguity. :func:`negative_gamma_tails` returns δ and the tail amplitudes.

All functions are dimensionless, array in / array out (c broadcasts with the parameters), and compose
with jit, vmap and grad in c and in every parameter (γ, χ… come from :func:`~jaxcouette.solve_gas` and
:func:`~jaxcouette.solve_impurity` with their implicit-function derivatives).
"""
from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import erfc

from . import cache
from ._batching import bucketed, chunked
from ._config import is_concrete
from ._validate import check_real, choice
from .gas import solve_gas
from .impurity import solve_impurity
from .quadrature import get_rule
from .special import erfcx, sigma_kernel
from .system import resolve, with_species_axis

__all__ = ["velocity_marginal", "velocity_distribution", "velocity_density", "plane_marginal", "tail_constant",
           "negative_gamma_tails", "NegativeGammaTails", "BulkState", "bulk_state"]

_LOG2PI = math.log(2.0 * math.pi)
# logistic map of the single integrals: t in [T_LO, T_HI]; w_end e^{T_LO} ~ 1e-15 w_end is the
# omitted lower piece (added as w_lo I(0)), e^{-C e^{T_HI}} the omitted part before the cut
_T_LO, _T_HI = -34.0, 10.0
# inner sinh map of the double integrals: tau in [-TAU, TAU]
_TAU = 12.0
_W_TAIL = 70.0  # the w-integrands decay at least like e^{-b w}: cut at 70/b


class BulkState(NamedTuple):
    """The reduced parameters that fix the distribution (gas problem form; docs/theory.md §7.1 mapping for the
    impurity): shear ``a``, drag ``z``, curvature ``gamma``, ``scale`` = (T_ref/T)^{1/2} of the species
    (1 for the gas, (χ/τ)^{1/2} for the impurity: c̃ = scale·c), ``pos_scale`` (position in gas units →
    mapped position: 1 for the gas, β(μ/τ)^{1/2} for the impurity)."""

    a: jax.Array
    z: jax.Array
    gamma: jax.Array
    scale: jax.Array
    pos_scale: jax.Array


def _r_of_w(w, z):
    """r(w) = (2/z)(e^{zw/2} - 1) = w expm1(x)/x, x = zw/2 (smooth at z = 0)."""
    x = 0.5 * z * w
    small = jnp.abs(x) < 1e-4
    xs = jnp.where(small, 1.0, x)
    E = jnp.where(small, 1.0 + x / 2.0 + x**2 / 6.0 + x**3 / 24.0, jnp.expm1(xs) / xs)
    return w * E


def _w_of_r(r, z):
    """Inverse of :func:`_r_of_w`: w = (2/z) log1p(zr/2) (needs 1 + zr/2 > 0)."""
    x = 0.5 * z * r
    small = jnp.abs(x) < 1e-4
    xs = jnp.where(small, 1.0, x)
    L = jnp.where(small, 1.0 - x / 2.0 + x**2 / 3.0 - x**3 / 4.0, jnp.log1p(jnp.where(xs > -1.0, xs, -0.5)) / xs)
    return r * L


def _cut(cy, gamma, z, sh):
    """Cut of the characteristic (γ > 0): the roots r* > 0 > r_- of D(r) = 1 + 2γŝ r c_y − γ r² c_y²,
    w* = w(r*) and whether it exists (γ > 0, c_y ≠ 0, and r* reachable: 1 + z r*/2 > 0)."""
    ac = jnp.abs(cy)
    pos = (gamma > 0) & (ac > 0)
    g = jnp.where(pos, gamma, 1.0)
    acs = jnp.where(pos, ac, 1.0)
    sc = sh * jnp.sign(cy)
    root = jnp.sqrt(sc**2 + 1.0 / g)
    # r* |c| = sc + root, r_- |c| = sc - root; the sum or the product form, whichever has no cancellation
    big = jnp.where(sc >= 0, sc + root, (1.0 / g) / (root - sc))
    small = jnp.where(sc >= 0, -(1.0 / g) / (root + sc), sc - root)
    rstar, rminus = big / acs, small / acs
    ok = pos & (1.0 + 0.5 * z * rstar > 0)
    wstar = _w_of_r(jnp.where(ok, rstar, 1.0), z)
    return ok, wstar, rstar, rminus


def _single(cx, cy, cz, k, a, z, gamma, sh, n):
    """∫ dw e^{-(1-kz/2)w} (2π)^{-k/2} D^{-(k+2)/2} exp(-e^{zw} Q/(2D)) with Q = (c_x + awc_y)² + c_y² + c_z²
    (terms present for k = 3: x, y, z; k = 2: x, y; k = 1: y), on the logistic map (``n`` nodes)."""
    ok, wstar, rstar, rminus = _cut(cy, gamma, z, sh)
    b = 1.0 - 0.5 * k * z
    # beyond the cut or the tail end nothing is left: e^{-70} of the integrand's scale
    # (for b < 1/6, i.e. z near 2/k, the factor exp(-e^{zw}Q/2D) ends the integrand before w = 420)
    w_tail = _W_TAIL / jnp.maximum(b, 1.0 / 6.0)
    use_cut = ok & (wstar < w_tail)
    wend = jnp.where(use_cut, wstar, w_tail)[..., None]
    t = jnp.asarray(np.linspace(_T_LO, _T_HI, n))
    h = (_T_HI - _T_LO) / (n - 1)
    rho = jax.nn.sigmoid(t)
    om = jax.nn.sigmoid(-t)
    w = wend * rho
    dw = wend * rho * om * h
    zz = z[..., None]
    r = _r_of_w(w, zz)
    cy_ = cy[..., None]
    g_ = gamma[..., None]
    sh_ = sh[..., None]
    # near the cut D = γ c_y² (r* − r)(r − r_-), r* − r = e^{zw/2} r(w* − w) (no cancellation)
    drs = jnp.exp(0.5 * zz * w) * _r_of_w(wend * om, zz)
    D_cut = g_ * cy_**2 * drs * (r - rminus[..., None])
    D_gen = 1.0 + 2.0 * g_ * sh_ * r * cy_ - g_ * (r * cy_) ** 2
    D = jnp.where(use_cut[..., None], D_cut, D_gen)
    good = D > 0
    Ds = jnp.where(good, D, 1.0)
    Q = cy_**2
    if k >= 2:
        Q = Q + (cx[..., None] + a[..., None] * w * cy_) ** 2
    if k == 3:
        Q = Q + cz[..., None] ** 2
    logI = -(1.0 - 0.5 * k * zz) * w - 0.5 * k * _LOG2PI - 0.5 * (k + 2) * jnp.log(Ds) - jnp.exp(zz * w) * Q / (2.0 * Ds)
    I = jnp.where(good, jnp.exp(logI), 0.0)
    # below t = T_LO: ∫_0^{w_lo} I dw ≈ w_lo I(0), I(0) = (2π)^{-k/2} e^{-Q(0)/2}
    Q0 = cy**2 + (cx**2 if k >= 2 else 0.0) + (cz**2 if k == 3 else 0.0)
    lo = wend[..., 0] * math.exp(_T_LO) * jnp.exp(-0.5 * k * _LOG2PI - 0.5 * Q0)
    val = jnp.sum(I * dw, axis=-1) + lo
    # the density at c = 0 diverges where the w-integrand does not decay (b <= 0)
    return jnp.where((Q0 == 0) & (b <= 0), jnp.inf, val)


def _inner(c, w, lam, z, gamma, n_tau, kap=1.0):
    """g(w) = density of c_i given w (``lam`` = λ(w): c_i = λ c_y + e^{-zw/2} D^{1/2} ε): the η_y integral
    ∫ dρ [weight] N(c; λ c_y, e^{-zw} D) on a sinh map centred on the Gaussian (ψ = 0) estimate of its peak.
    ψ >= 0: ρ = η_y, D = 1/(1+ψρ²), weight N(ρ); ψ < 0: ρ = ξ, D = 1 + |ψ|ρ², weight N(η) D^{-3/2}, η² = ρ²/D.
    Shapes: c, z, gamma (...); w, lam (..., n_w); returns (..., n_w)."""
    c_ = c[..., None]
    zz = z[..., None]
    psi = gamma[..., None] * sigma_kernel(w, zz) ** 2
    ehalf = jnp.exp(0.5 * zz * w)
    # peak estimate (κ = cos θ, the factor of the Gaussian part): precision 1 + λ²/κ² (+ ψ c² e^{zw}/κ² for
    # ψ > 0), mean λ c e^{zw/2}/(κ² + λ²)
    k2 = jnp.asarray(kap, dtype=float) ** 2
    prec = 1.0 + (lam**2 + jnp.maximum(psi, 0.0) * (c_ * ehalf) ** 2) / k2
    m = lam * c_ * ehalf / (k2 + lam**2)
    sd = jax.lax.rsqrt(prec)
    tau = jnp.asarray(np.linspace(-_TAU, _TAU, n_tau))
    htau = 2.0 * _TAU / (n_tau - 1)
    rho = m[..., None] + sd[..., None] * jnp.sinh(tau)
    drho = sd[..., None] * jnp.cosh(tau) * htau
    p = psi[..., None]
    posp = p >= 0
    D = jnp.where(posp, 1.0 / (1.0 + p * rho**2), 1.0 - p * rho**2)
    eta2 = jnp.where(posp, rho**2, rho**2 / D)
    xi = jnp.where(posp, rho * jnp.sqrt(D), rho)
    logwt = -0.5 * eta2 - 0.5 * _LOG2PI + jnp.where(posp, 0.0, -1.5 * jnp.log(D))
    ez = (1.0 / ehalf)[..., None]
    var = (k2[..., None] if k2.ndim else k2) * ez**2 * D
    mean = lam[..., None] * ez * xi
    logN = -0.5 * (c_[..., None] - mean) ** 2 / var - 0.5 * jnp.log(2.0 * math.pi * var)
    return jnp.sum(jnp.exp(logwt + logN) * drho, axis=-1)


def _logistic(w_lo, w_hi, n, t_lo=_T_LO, t_hi=-_T_LO):
    """Nodes and weights of ∫_{w_lo}^{w_hi} dw on w = w_lo + (w_hi − w_lo) expit(t), t ∈ [t_lo, t_hi] uniform
    (nodes cluster geometrically at both ends: e^{-34} of the interval is left out at each). Shapes (...) ->
    (..., n)."""
    t = jnp.asarray(np.linspace(t_lo, t_hi, n))
    h = (t_hi - t_lo) / (n - 1)
    L = (w_hi - w_lo)[..., None]
    rho = jax.nn.sigmoid(t)
    return w_lo[..., None] + L * rho, L * rho * jax.nn.sigmoid(-t) * h


def _edge_w(c, a, z, gamma):
    """Where the support edge of c_x given w, |c_x| = a w c_y,max(w) = (a/√γ) B(zw/2), B(x) = x/(e^x − 1),
    passes |c| (γ > 0): w_e = 2 x_e/z with B(x_e) = q = |c|√γ/a; exists for q < 1, z > 0 or q > 1, z < 0.
    Newton on x − q(e^x − 1) = 0 (concave; monotone from the starts below). Returns (exists, w_e)."""
    ok = (gamma > 0) & (a > 0) & (z != 0) & (c != 0)
    q = jnp.where(ok, jnp.abs(c) * jnp.sqrt(jnp.where(ok, gamma, 1.0)) / jnp.where(ok, a, 1.0), 0.5)
    ok = ok & jnp.where(z > 0, q < 1.0, q > 1.0)
    q = jnp.where(ok, q, 0.5)
    x = jnp.where(q < 1.0, 2.0 * jnp.log(1.0 / q) + 2.0, -q)
    for _ in range(60):
        x = x - (x - q * jnp.expm1(x)) / (1.0 - q * jnp.exp(x))
    we = 2.0 * x / jnp.where(z != 0, z, 1.0)
    return ok & (we > 0), jnp.where(ok, we, 1.0)


def _marginal_xz(c, component, a, z, gamma, rule, n_tau):
    """φ_z (outer w on the package's rule) or φ_x (outer w split at the support edge w_e(c), logistic maps on
    [0, w_e] and [w_e, w_tail]) at s = 0."""
    g0 = jnp.exp(-0.5 * c**2) / math.sqrt(2.0 * math.pi)  # g(0) = N(c; 0, 1)
    if component == "z":
        x_np, W_np = get_rule(rule).nodes()
        w = jnp.broadcast_to(jnp.asarray(x_np), c.shape + (x_np.size,))
        g = _inner(c, w, jnp.zeros_like(w), z, gamma, n_tau)
        # ∫ e^{-w} g dw = g(0) + ∫ e^{-w}(g − g(0)) dw: the rule integrates a function vanishing at w = 0 (no
        # piece below x_min, no trapezoid end correction h²/12 e^{u_min} g(0) ~ 1e-9 left)
        return g0 + jnp.sum(jnp.asarray(W_np) * (g - g0[..., None]), axis=-1)
    n = _n_split(rule)
    w_tail = jnp.full_like(c, _W_TAIL)
    has, we = _edge_w(c, a, z, gamma)
    we = jax.lax.stop_gradient(jnp.where(has, jnp.minimum(we, _W_TAIL), _W_TAIL))  # the value does not depend on it
    w1, d1 = _logistic(jnp.zeros_like(c), we, n)
    w2, d2 = _logistic(we, w_tail, n)
    w = jnp.concatenate([w1, w2], axis=-1)
    dw = jnp.concatenate([d1, d2], axis=-1)
    g = _inner(c, w, -a[..., None] * w, z, gamma, n_tau)
    lo = w1[..., 0] * g0  # ∫_0^{w_lo} (w_lo ~ 1e-15 w_e)
    return jnp.sum(dw * jnp.exp(-w) * g, axis=-1) + lo


# ----------------------------------------------------------------------------- state
def _lift(x, ref):
    """``x`` as a tracer of the trace ``ref`` belongs to (value exactly ``x``): inside ``jit``/``vmap`` the
    solvers must take their traced path even when the parameters are Python numbers (their concrete path
    pads on the host)."""
    if x is None or not is_concrete(x) or is_concrete(ref):
        return x
    r = jnp.ravel(jnp.asarray(ref))
    zero = jnp.where(False, jax.lax.stop_gradient(r[0] if r.size else jnp.zeros(())), 0.0)
    return jnp.asarray(x, dtype=float) + zero


def bulk_state(*, a, alpha=None, z=None, model=None, mass_ratio=None, size_ratio=None, alpha12=None,
               rule="default", like=None, system=None):
    """:class:`BulkState` of the gas (``mass_ratio=None``) or of the impurity, from :func:`solve_gas`
    or :func:`solve_impurity` (γ, and for the impurity ã = a/β, z̃ = z₁/β, γ̃ = τγ/(μβ²), χ, τ).
    ``like``: the velocity argument; when it is traced, so are the solves. ``system``: a
    :class:`~jaxcouette.System` in place of the keywords (with tracers: the impurity's state;
    the caller puts the species on a trailing axis, :func:`jaxcouette.system.with_species_axis`)."""
    kw = resolve(system, "the distribution", alpha=alpha, z=z, model=model, mass_ratio=mass_ratio,
                 size_ratio=size_ratio, alpha12=alpha12)
    alpha, z, model, mass_ratio, size_ratio, alpha12 = kw.values()
    if like is not None and not is_concrete(like):
        a = _lift(a, like)
    if mass_ratio is None:
        if alpha12 is not None:
            raise ValueError("alpha12 is an impurity parameter: give mass_ratio too (or leave alpha12 out)")
        s = solve_gas(a, alpha=alpha, z=z, model=model, rule=rule, errors="raise" if is_concrete(a, alpha, z)
                      else "nan")
        one = jnp.ones_like(s.gamma)
        return BulkState(s.a, s.z, s.gamma, one, one)
    if alpha is None:
        raise ValueError("the impurity needs alpha (restitution in (0, 1]); z alone does not fix its laws")
    if z is not None:
        raise ValueError("give alpha, not z, for the impurity (its laws beta, z1, tau need alpha)")
    concrete = is_concrete(a, alpha, alpha12, mass_ratio, size_ratio)
    s = solve_impurity(a, alpha=alpha, alpha12=alpha12, mass_ratio=mass_ratio, size_ratio=size_ratio, model=model,
                       rule=rule, errors="raise" if concrete else "nan")
    mu = jnp.asarray(mass_ratio, dtype=float)
    pos_scale = s.beta * jnp.sqrt(mu / s.tau)
    return BulkState(s.a_t, s.z_t, s.gamma_t, jnp.sqrt(s.chi / s.tau), pos_scale)


def _normaliser(st, rule):
    """Density of the formal solution: 1 for γ >= 0; 1 − δ, δ = ∫ e^{-w} erfc(θ̃) dw, for γ < 0."""
    x_np, W_np = get_rule(rule).nodes()
    w = jnp.asarray(x_np)
    g = st.gamma[..., None]
    neg = g < 0
    sig = sigma_kernel(w, st.z[..., None])
    th = jnp.where(neg, 1.0 / (jnp.maximum(sig, 1e-300) * jnp.sqrt(2.0 * jnp.abs(jnp.where(neg, g, -1.0)))), 30.0)
    delta = jnp.sum(jnp.asarray(W_np) * erfc(jnp.minimum(th, 30.0)), axis=-1)
    return 1.0 - jnp.where(st.gamma < 0, delta, 0.0)


def _common(c_names, cs, params, rule):
    """Common checks of the public functions: the velocity arguments are real; the rule resolves."""
    cache.configure()
    for name, c in zip(c_names, cs):
        check_real(name, c)
    return get_rule(rule)


def _n_single(rule):
    return max(200, int(getattr(rule, "n", 128)) + 72)


def _n_tau(rule):
    return int(getattr(rule, "n", 128)) + 33


def _n_split(rule):
    return int(round(3.125 * int(getattr(rule, "n", 128))))


# ----------------------------------------------------------------------------- public
def velocity_marginal(c, *, component, a, alpha=None, z=None, model=None, mass_ratio=None, size_ratio=None,
                      alpha12=None, rule="default", system=None):
    r"""Marginal distribution φ_i(c) of one component of the peculiar velocity at the plane of extremal
    temperature, c = V_i/(T/m)^{1/2}, normalised to ∫φ dc = 1.

    Args:
        c: reduced velocity (any real; array-like, broadcasts with the parameters).
        component: ``"x"`` (flow direction), ``"y"`` (gradient direction) or ``"z"`` (vorticity).
        a, alpha, z, model: the gas state as in :func:`~jaxcouette.solve_gas` (a >= a_c).
        mass_ratio: None for the gas; μ = m₁/m₂ > 0 for the impurity (then ``alpha`` is required, and
            ``size_ratio``, ``alpha12`` as in :func:`~jaxcouette.solve_impurity`); the impurity's c is
            reduced by its own thermal speed (T₁/m₁)^{1/2}.
        rule: quadrature level of the w-integrals (``"fast"``, ``"default"``, ``"precise"``, a node count
            or a rule object).
        system: a :class:`~jaxcouette.System` in place of ``alpha``/``z``, ``model`` and the impurity
            keywords (keywords given as well must equal its values). A system with tracers gives the
            tracer's distribution (several tracers: a trailing species axis, ``c.shape + (n_tracers,)``);
            ``system.gas()`` the gas's.

    Returns:
        Array of the broadcast shape. Accuracy (``"default"``, |c| <= 5; measured against independent
        quadratures, docs/distribution.md): φ_y ≲ 2e-13 relative (one w-integral, logistic map to the
        cut), φ_z ≲ 2e-13, φ_x ≲ 3e-12 (w-integral of an η_y-integral; "fast": 1e-5 for φ_x). For γ < 0 the
        x and z marginals follow their |c|⁻³ tails to |c| ≈ 10³ (beyond, the inner map is too short).

    Equations (module docstring): φ_y = ∫ e^{-(1-z/2)w} (2π)^{-1/2} D^{-3/2} e^{-e^{zw}c²/(2D)} dw,
    D = 1 − γ r(w)² c², cut at D = 0 for γ > 0. Large |c|: φ_y ≈ K(γ,z) e^{-c²/2}/(√(2π) c²)
    (:func:`tail_constant`); γ < 0: φ_i ≈ Im(P_ii/p)/(π|c|³) (:func:`negative_gamma_tails`), and the
    result is divided by the formal solution's density 1 − δ. For z >= 2 (impurity) φ_y(0) = inf.
    """
    choice("component", component, ("x", "y", "z"))
    r = _common(("c",), (c,), None, rule)
    c, a = with_species_axis(system, c, a)
    st = bulk_state(a=a, alpha=alpha, z=z, model=model, mass_ratio=mass_ratio, size_ratio=size_ratio,
                    alpha12=alpha12, rule=r, like=c, system=system)
    return _dispatch(_marginal_jit, (c,) + tuple(st[:4]), (component, r))


def _dispatch(core, arrays, static):
    """Concrete calls: padded to a few batch lengths (one compiled program per bucket, jaxcouette._batching);
    traced calls: the jitted core directly."""
    if is_concrete(*arrays):
        return bucketed(core, arrays, *static)
    with cache.guard():
        return core(*(jnp.asarray(x, dtype=float) for x in arrays), *static)


def _marginal_core(c, a, z, g, k, component, rule):
    c, a, z, g, k = jnp.broadcast_arrays(c, a, z, g, k)
    norm = _normaliser(BulkState(a, z, g, k, k), rule)
    ct = k * c
    if component == "y":
        fn = lambda cc, aa, zz, gg: _single(None, cc, None, 1, aa, zz, gg, jnp.zeros_like(cc), _n_single(rule))  # noqa: E731
        val = chunked(fn, (ct, a, z, g), chunk=64)
    else:
        fn = lambda cc, aa, zz, gg: _marginal_xz(cc, component, aa, zz, gg, rule, _n_tau(rule))  # noqa: E731
        val = chunked(fn, (ct, a, z, g), chunk=8)
    return k * val / norm


_marginal_jit = jax.jit(_marginal_core, static_argnums=(5, 6))


def _plane_edges(c, ct, st, a, z, gamma, n_roots=3, n_scan=96):
    """Up to ``n_roots`` values of w where the support edge of c_θ given w, |λ(w)| c_y,max(w),
    λ = sinθ − aw cosθ, c_y,max = e^{-zw/2}/(√γ σ(w)), passes |c| (γ > 0): sign changes on a log grid
    of w ∈ [1e-6, 70], refined by bisection; missing roots are returned as 70 (sorted)."""
    ok = (gamma > 0)[..., None]
    g = jnp.where(ok, gamma[..., None], 1.0)
    wk = jnp.asarray(np.geomspace(1e-6, _W_TAIL, n_scan))

    def h(w):
        lam = st[..., None] - a[..., None] * w * ct[..., None]
        cmax = jnp.exp(-0.5 * z[..., None] * w) / (jnp.sqrt(g) * sigma_kernel(w, z[..., None]))
        return jnp.abs(lam) * cmax - jnp.abs(c)[..., None]

    hk = h(wk)
    change = ok & (jnp.sign(hk[..., :-1]) != jnp.sign(hk[..., 1:]))
    lo = jnp.broadcast_to(wk[:-1], change.shape)
    hi = jnp.broadcast_to(wk[1:], change.shape)
    hlo = hk[..., :-1]
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        hm = h(mid)
        left = jnp.sign(hm) == jnp.sign(hlo)
        lo, hi, hlo = jnp.where(left, mid, lo), jnp.where(left, hi, mid), jnp.where(left, hm, hlo)
    roots = jnp.where(change, 0.5 * (lo + hi), _W_TAIL)
    return jnp.sort(roots, axis=-1)[..., :n_roots]


def _marginal_plane(c, theta, a, z, gamma, rule, n_tau):
    """φ_θ(c) of c_θ = cos θ c_x + sin θ c_y at s = 0: outer w split at the support edges, logistic maps."""
    ct, st = jnp.cos(theta), jnp.sin(theta)
    roots = jax.lax.stop_gradient(_plane_edges(c, ct, st, a, z, gamma))
    pts = jnp.concatenate([jnp.zeros_like(c)[..., None], roots, jnp.full_like(c, _W_TAIL)[..., None]], axis=-1)
    n = (3 * _n_split(rule)) // 2  # 600 per interval for "default" (400 left 2e-10 in the ±45° densities)
    ws, ds = [], []
    for i in range(pts.shape[-1] - 1):
        wi, di = _logistic(pts[..., i], pts[..., i + 1], n)
        ws.append(wi)
        ds.append(di)
    w = jnp.concatenate(ws, axis=-1)
    dw = jnp.concatenate(ds, axis=-1)
    g = _inner(c, w, st[..., None] - a[..., None] * w * ct[..., None], z, gamma, n_tau, kap=ct[..., None])
    g0 = jnp.exp(-0.5 * c**2) / math.sqrt(2.0 * math.pi)
    return jnp.sum(dw * jnp.exp(-w) * g, axis=-1) + ws[0][..., 0] * g0


def plane_marginal(c, *, angle, a, alpha=None, z=None, model=None, mass_ratio=None, size_ratio=None, alpha12=None,
                   rule="default", system=None):
    r"""Marginal φ_θ(c) of c_θ = cos θ c_x + sin θ c_y, the velocity component along the direction at angle θ
    (radians, |θ| < π/2, from the flow direction towards the gradient direction) in the shear plane, at the
    plane of extremal temperature; normalised to 1. Its second moment is
    cos²θ P_xx/p + sin 2θ P_xy/p + sin²θ P_yy/p (θ = ±π/4 give P_xy), and the tilt of the distribution
    shows in how it depends on θ. Same integral as :func:`velocity_marginal` ``"x"`` (θ = 0) with
    λ(w) = sin θ − aw cos θ; the outer w-integral is split where the support edge of c_θ given w passes c
    (up to three such w). Arguments (``system`` too) and accuracy as :func:`velocity_marginal`; about 2× its
    cost for "x"."""
    check_real("angle", angle, -math.pi / 2, math.pi / 2, lo_open=True, hi_open=True)
    r = _common(("c",), (c,), None, rule)
    c, a, angle = with_species_axis(system, c, a, angle)
    st = bulk_state(a=a, alpha=alpha, z=z, model=model, mass_ratio=mass_ratio, size_ratio=size_ratio,
                    alpha12=alpha12, rule=r, like=c, system=system)
    return _dispatch(_plane_jit, (c,) + tuple(st[:4]) + (angle,), (r,))


@functools.partial(jax.jit, static_argnums=(6,))
def _plane_jit(c, a, z, g, k, th, r):
    c, a, z, g, k, th = jnp.broadcast_arrays(c, a, z, g, k, th)
    norm = _normaliser(BulkState(a, z, g, k, k), r)
    fn = lambda cc, aa, zz, gg, tt: _marginal_plane(cc, tt, aa, zz, gg, r, _n_tau(r))  # noqa: E731
    return k * chunked(fn, (k * c, a, z, g, th), chunk=4) / norm


def _position(position, st):
    """Mapped ŝ = s'/(1 − γ s'²)^{1/2} of a position s (units (T0/m2)^{1/2}); NaN outside the bulk."""
    sp = jnp.asarray(position, dtype=float) * st.pos_scale
    t = 1.0 - st.gamma * sp**2
    return jnp.where(t > 0, sp / jnp.sqrt(jnp.where(t > 0, t, 1.0)), jnp.nan)


def _check_position(position, st):
    if position is None:
        return 0.0
    check_real("position", position)
    if is_concrete(position, st.gamma, st.pos_scale):
        sp = np.asarray(position, dtype=float) * np.asarray(st.pos_scale)
        bad = np.asarray(st.gamma) * sp**2 >= 1.0
        if np.any(bad):
            raise ValueError("position must lie inside the bulk, |position| < gamma^{-1/2} (where the temperature "
                             f"T0(1 - gamma position^2) is positive); gamma = {float(np.max(np.asarray(st.gamma))):.6g}")
    return position


def _split(c, n, name):
    check_real(name, c)
    c = (np if is_concrete(c) else jnp).asarray(c, dtype=float)
    if c.ndim == 0 or c.shape[-1] != n:
        raise ValueError(f"{name} must be an array whose last axis holds the {n} velocity components "
                         f"({', '.join('c_' + k for k in 'xyz'[:n])}), got shape {c.shape}")
    return [c[..., i] for i in range(n)]


def velocity_distribution(c, *, a, alpha=None, z=None, model=None, mass_ratio=None, size_ratio=None,
                          alpha12=None, position=None, rule="default", system=None):
    r"""Joint density φ_xy(c_x, c_y) of the shear-plane components (c_z integrated out), normalised to 1.

    .. math::

        \varphi_{xy} = \int_0^{w^*} \frac{e^{-(1-z)w}dw}{2\pi D^2}
            \exp\Big(-e^{zw}\frac{(c_x+awc_y)^2 + c_y^2}{2D}\Big)

    Args:
        c: array of shape ``(..., 2)``: (c_x, c_y) in the last axis (reduced as in :func:`velocity_marginal`);
            returns shape ``(...)``.
        position: distance s from the plane of extremal temperature in the scaled coordinate (ds = ν dy), in
            units of the central thermal speed (T0/m₂)^{1/2}; |position| < γ^{-1/2} for γ > 0. c is then
            reduced by the local thermal speed and D = 1 + 2γŝ r c_y − γ r² c_y²,
            ŝ = position/(1 − γ position²)^{1/2}. Default: the centre.
        Others (``system`` too; several tracers: shape ``(..., n_tracers)``) as :func:`velocity_marginal`.

    The shear shows as the tilt: each w-component is a Gaussian elongated along c_x = −aw c_y.
    Accuracy ≲ 1e-12 relative (one w-integral on the logistic map to the cut).
    """
    r = _common((), (), None, rule)
    cx, cy = _split(c, 2, "c")
    cx, cy, a, position = with_species_axis(system, cx, cy, a, position)
    st = bulk_state(a=a, alpha=alpha, z=z, model=model, mass_ratio=mass_ratio, size_ratio=size_ratio,
                    alpha12=alpha12, rule=r, like=c, system=system)
    pos = _check_position(position, st)
    return _dispatch(_joint_jit, (cx, cy, 0.0) + tuple(st) + (pos,), (2, r))


def _joint_core(cx, cy, cz, a, z, g, k, ps, pos, dim, rule):
    cx, cy, cz, a, z, g, k, ps, pos = jnp.broadcast_arrays(cx, cy, cz, a, z, g, k, ps, pos)
    st_b = BulkState(a, z, g, k, ps)
    sh = _position(pos, st_b)
    norm = _normaliser(st_b, rule)
    n = _n_single(rule)
    fn = lambda x, y, zc, aa, zz, gg, ss: _single(x, y, zc, dim, aa, zz, gg, ss, n)  # noqa: E731
    val = chunked(fn, (k * cx, k * cy, k * cz, a, z, g, sh), chunk=64)
    return k**dim * val / norm


_joint_jit = jax.jit(_joint_core, static_argnums=(9, 10))


def velocity_density(c, *, a, alpha=None, z=None, model=None, mass_ratio=None, size_ratio=None,
                     alpha12=None, position=None, rule="default", system=None):
    r"""The full reduced distribution φ(c) = g (T/m)^{3/2}/n, normalised to ∫φ d³c = 1 (module docstring):

    .. math::

        \varphi(c) = \int_0^{w^*} \frac{e^{-(1-3z/2)w}dw}{(2\pi)^{3/2}D^{5/2}}
            \exp\Big(-e^{zw}\frac{(c_x+awc_y)^2 + c_y^2 + c_z^2}{2D}\Big).

    ``c``: shape ``(..., 3)`` (c_x, c_y, c_z); ``position`` as in :func:`velocity_distribution` (away from the
    centre the odd moments carry the heat flux, q_y/(p (T/m)^{1/2}) = γŝQ_y). φ(0) = inf for z >= 2/3 (the
    drag piles particles up at V = 0 faster than the relaxation removes them; "viscosity" at α <= 0.2).
    Accuracy ≲ 1e-12 relative. Other arguments (``system`` too) as :func:`velocity_distribution`.
    """
    r = _common((), (), None, rule)
    cx, cy, cz = _split(c, 3, "c")
    cx, cy, cz, a, position = with_species_axis(system, cx, cy, cz, a, position)
    st = bulk_state(a=a, alpha=alpha, z=z, model=model, mass_ratio=mass_ratio, size_ratio=size_ratio,
                    alpha12=alpha12, rule=r, like=c, system=system)
    pos = _check_position(position, st)
    return _dispatch(_joint_jit, (cx, cy, cz) + tuple(st) + (pos,), (3, r))


def tail_constant(gamma, z):
    r"""K(γ, z) of the γ >= 0 large-|c| law φ_y(c) ≈ K e^{-c²/2}/(√(2π) c²) (relative corrections O(c⁻²)):
    K = ∫_0^∞ e^{-zv/2 − γv²/2} dv = (π/(2γ))^{1/2} erfcx(z/(2(2γ)^{1/2})); K(0, z) = 2/z, K(γ, 0) = (π/(2γ))^{1/2}.
    From the Laplace expansion of the w-integral at w = v/c² → 0 (docs/distribution.md)."""
    check_real("gamma", gamma, 0.0, None)
    check_real("z", z, 0.0, None)
    g = jnp.asarray(gamma, dtype=float)
    z = jnp.asarray(z, dtype=float)
    pos = g > 0
    gs = jnp.where(pos, g, 1.0)
    val = jnp.sqrt(math.pi / (2.0 * gs)) * erfcx(z / (2.0 * jnp.sqrt(2.0 * gs)))
    return jnp.where(pos, val, 2.0 / jnp.where(z > 0, z, jnp.nan))


class NegativeGammaTails(NamedTuple):
    """γ < 0: density deficit δ of the formal solution (∫ φ_formal = 1 − δ) and the amplitudes A_i of
    its algebraic tails φ_i ≈ A_i/|c|³ (already divided by 1 − δ, as the marginals are):
    A_i = Im(P_ii/p)_± / (π (1 − δ)), in the species' own reduced velocity."""

    delta: jax.Array
    Ax: jax.Array
    Ay: jax.Array
    Az: jax.Array


def negative_gamma_tails(*, a, alpha=None, z=None, model=None, mass_ratio=None, size_ratio=None, alpha12=None,
                         rule="default", system=None):
    r""":class:`NegativeGammaTails` at a state of the γ < 0 branch (zeros for γ >= 0).

    With θ̃ = (2|γ|)^{-1/2}/σ(w) (the mapped γ̃, z̃, ã for the impurity):
    Im(P_zz/p) = ∫e^{-(1+z)w} √π θ̃ e^{-θ̃²} dw (= :func:`~jaxcouette.ffunctions.pv_imaginary_part`),
    Im(P_yy/p) = ∫e^{-(1+z)w} 2√π θ̃³ e^{-θ̃²} dw, Im(P_xx/p) = Im(P_zz/p) + a² ∫e^{-(1+z)w} w² 2√π θ̃³ e^{-θ̃²} dw,
    and A_i = Im(P_ii/p)/(π (1 − δ) scale²), scale = (χ/τ)^{1/2} for the impurity (its c is c̃/scale), 1 for the
    gas. δ = ∫e^{-w} erfc(θ̃) dw. Arguments (``system`` too) as :func:`velocity_marginal`."""
    r = get_rule(rule)
    cache.configure()
    a = with_species_axis(system, a)
    st = bulk_state(a=a, alpha=alpha, z=z, model=model, mass_ratio=mass_ratio, size_ratio=size_ratio,
                    alpha12=alpha12, rule=r, system=system)
    x_np, W_np = r.nodes()
    zz = st.z[..., None]
    b = 1.0 + zz
    w = jnp.asarray(x_np) / b
    W = jnp.asarray(W_np) / b
    g = st.gamma[..., None]
    neg = g < 0
    sig = sigma_kernel(w, zz)
    th2 = jnp.where(neg, 0.5 / (jnp.maximum(sig, 1e-300) ** 2 * jnp.abs(jnp.where(neg, g, -1.0))), 0.0)
    e = jnp.where(neg, jnp.exp(-th2), 0.0)
    im_a = math.sqrt(math.pi) * jnp.sqrt(th2) * e
    im_phi2 = 2.0 * th2 * im_a
    Izz = jnp.sum(W * im_a, axis=-1)
    Iyy = jnp.sum(W * im_phi2, axis=-1)
    Ixx = Izz + st.a**2 * jnp.sum(W * w**2 * im_phi2, axis=-1)
    norm = _normaliser(st, r)
    fac = 1.0 / (math.pi * norm * st.scale**2)
    return NegativeGammaTails(1.0 - norm, Ixx * fac, Iyy * fac, Izz * fac)

