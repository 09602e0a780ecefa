r"""Gaussian averages :math:`A, \Phi_2, \Psi_2, \Psi_4` and the kernel :math:`\sigma(w)`.

For a standard normal :math:`\xi` and :math:`\psi > 0`, :math:`\theta = (2\psi)^{-1/2}`:

.. math::

    A(\psi)   = \langle 1/(1+\psi\xi^2)\rangle = \sqrt\pi\,\theta\,\mathrm{erfcx}(\theta), \qquad
    \Phi_2    = \langle \xi^2/(1+\psi\xi^2)\rangle = (1-A)/\psi,

    \Psi_2 = -A' = \langle \xi^2/(1+\psi\xi^2)^2\rangle = (A-\Phi_2)/(2\psi), \qquad
    \Psi_4 = -\Phi_2' = \langle \xi^4/(1+\psi\xi^2)^2\rangle = (\Phi_2-\Psi_2)/\psi .

For :math:`\psi < 0` the principal-value continuation is used,
:math:`A = 2\tilde\theta D(\tilde\theta)`, :math:`\tilde\theta = (-2\psi)^{-1/2}` (:math:`D` = Dawson),
with the same identities. With :math:`t = 1/(2\psi)` (:math:`= \theta^2` or :math:`-\tilde\theta^2`):

.. math::

    \Phi_2 = 2t(1-A),\quad \Psi_2 = t[(1+2t)A - 2t],\quad \Psi_4 = 4t^2(1+t) - 2t^2(3+2t)A .

Numerics (THEORY §8.1, §8.3): for :math:`|\psi| < \psi_s = 0.01` a Horner evaluation of the
asymptotic series (the same for both signs; 23–40 terms, cut where they fall below 1e-17 of the
first); otherwise the closed forms, which then only ever see :math:`\theta \le 7.07` — so the
cancellation of :math:`\sqrt\pi\theta\,\mathrm{erfcx}(\theta)-1` at large :math:`\theta` is never
reached. Each branch receives a safe argument (the "double-where" trick), so neither values nor
derivatives of any order pick up NaN from the branch that is not selected. erfcx is W. J. Cody's
rational approximation (≤ 4.9e-16 on (0, 7.5]; ``jax.scipy.special.erfcx``: 1.0e-15). Measured
errors (vs 30-digit mpmath, 300 ψ in [0.01, 10]): A ≤ 5.9e-16, Φ₂ ≤ 1.9e-14, Ψ₂ ≤ 1.2e-12,
Ψ₄ ≤ 3.5e-11, worst just above the switch, where the closed forms cancel (Φ₂ = (1 − A)/ψ
amplifies A's rounding by 1/ψ); A − 1 and Φ₂ − 1 inherit the same floor there.
"""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jax.scipy.special import dawsn

__all__ = ["gaussian_averages", "A_fn", "Phi2_fn", "Psi2_fn", "Psi4_fn", "sigma_kernel", "erfcx", "PSI_SWITCH"]

PSI_SWITCH = 0.01
N_SERIES = 40
_SQRT_PI = math.sqrt(math.pi)
_INV_SQRT_PI = 1.0 / math.sqrt(math.pi)


def _dfact(n: int) -> float:
    """Double factorial n!! with (-1)!! = 1."""
    out = 1.0
    while n > 1:
        out *= n
        n -= 2
    return out


def _series(coef):
    """Coefficients c_k of a series in x = -psi, highest order first (for Horner), truncated at the
    first k whose term c_k psi_s^k is below 1e-17 c_0 (at most N_SERIES terms): shorter programs."""
    c = np.array([coef(k) for k in range(N_SERIES)])
    small = np.nonzero(c * PSI_SWITCH ** np.arange(N_SERIES) < 1e-17 * c[0])[0]
    n = int(small[0]) + 1 if small.size else N_SERIES
    return c[:n][::-1].copy()


# Coefficients of the asymptotic series in (-psi)^k.
_SERIES = {
    "A": _series(lambda k: _dfact(2 * k - 1)),
    "Phi2": _series(lambda k: _dfact(2 * k + 1)),
    "Psi2": _series(lambda k: (k + 1) * _dfact(2 * k + 1)),
    "Psi4": _series(lambda k: (k + 1) * _dfact(2 * k + 3)),
    # A - 1 and Phi2 - 1 without the constant term (divided by x = -psi): no cancellation as psi -> 0
    "Am1": _series(lambda k: _dfact(2 * k + 1)),
    "Phi2m1": _series(lambda k: _dfact(2 * k + 3)),
}


def _horner(coeffs, x):
    """Horner evaluation, unrolled: XLA fuses the chain (and its derivatives) into one loop over
    the nodes, ~2 ns per node for 40 terms (a ``fori_loop`` costs 5x that, its JVP 20x)."""
    acc = jnp.full_like(x, coeffs[0])
    for c in coeffs[1:]:
        acc = acc * x + c
    return acc


# W. J. Cody's rational approximations (CALERF, Math. Comp. 23 (1969) 631; netlib specfun) for
# erfcx on x > 0. On 0.46875 <= x <= 4 and x > 4 they give erfcx directly (no exp, no erfc), so
# there is no exp(x²)·erfc(x) product, whose rounding of x² alone costs ~x² ulp (50 ulp at x = 7).
_CODY_A = (3.16112374387056560e00, 1.13864154151050156e02, 3.77485237685302021e02, 3.20937758913846947e03,
           1.85777706184603153e-1)
_CODY_B = (2.36012909523441209e01, 2.44024637934444173e02, 1.28261652607737228e03, 2.84423683343917062e03)
_CODY_C = (5.64188496988670089e-1, 8.88314979438837594e00, 6.61191906371416295e01, 2.98635138197400131e02,
           8.81952221241769090e02, 1.71204761263407058e03, 2.05107837782607147e03, 1.23033935479799725e03,
           2.15311535474403846e-8)
_CODY_D = (1.57449261107098347e01, 1.17693950891312499e02, 5.37181101862009858e02, 1.62138957456669019e03,
           3.29079923573345963e03, 4.36261909014324716e03, 3.43936767414372164e03, 1.23033935480374942e03)
_CODY_P = (3.05326634961232344e-1, 3.60344899949804439e-1, 1.25781726111229246e-1, 1.60837851487422766e-2,
           6.58749161529837803e-4, 1.63153871373020978e-2)
_CODY_Q = (2.56852019228982242e00, 1.87295284992346725e00, 5.27905102951428412e-1, 6.05183413124413191e-2,
           2.33520497626869185e-3)


def _erfcx_pos(x):
    """erfcx(x) for x > 0 (Cody): three rational forms, each on a safe argument (double where)."""
    small = x <= 0.46875
    mid = (~small) & (x <= 4.0)
    # |x| <= 0.46875: erf = x P(x²)/Q(x²), erfcx = e^{x²}(1 - erf)
    xs = jnp.where(small, x, 0.0)
    ysq = xs * xs
    num, den = _CODY_A[4] * ysq, ysq
    for i in range(3):
        num, den = (num + _CODY_A[i]) * ysq, (den + _CODY_B[i]) * ysq
    r_small = jnp.exp(ysq) * (1.0 - xs * (num + _CODY_A[3]) / (den + _CODY_B[3]))
    # 0.46875 < x <= 4: erfcx = P(x)/Q(x)
    xm = jnp.where(mid, x, 1.0)
    num, den = _CODY_C[8] * xm, xm
    for i in range(7):
        num, den = (num + _CODY_C[i]) * xm, (den + _CODY_D[i]) * xm
    r_mid = (num + _CODY_C[7]) / (den + _CODY_D[7])
    # x > 4: erfcx = (1/sqrt(pi) - z R(z))/x, z = 1/x²
    xl = jnp.where(small | mid, 8.0, x)
    zsq = 1.0 / (xl * xl)
    num, den = _CODY_P[5] * zsq, zsq
    for i in range(4):
        num, den = (num + _CODY_P[i]) * zsq, (den + _CODY_Q[i]) * zsq
    r_large = (_INV_SQRT_PI - zsq * (num + _CODY_P[4]) / (den + _CODY_Q[4])) / xl
    return jnp.where(small, r_small, jnp.where(mid, r_mid, r_large))


def erfcx(x):
    r"""Scaled complementary error function :math:`e^{x^2}\mathrm{erfc}(x)` for :math:`x \ge 0`
    (W. J. Cody's rational approximations; relative error <= 4.9e-16 on (0, 7.5], the range A(ψ)
    uses; jax.scipy's version: 1.0e-15). NaN for x < 0 (not needed by the theory)."""
    x = jnp.asarray(x, dtype=float)
    return jnp.where(x >= 0, _erfcx_pos(jnp.where(x >= 0, x, 1.0)), jnp.nan)


@jax.custom_jvp
def _A_closed(psi):
    """A(psi) from erfcx (psi > 0) or Dawson (psi < 0); psi must be bounded away from 0.

    Its derivative A' = -Psi2 = -t[(1+2t)A - 2t], t = 1/(2 psi), is written in terms of A itself,
    so derivatives of any order cost no further erfcx/dawsn evaluations (and compile small).
    """
    # θ = (2|ψ|)^{-1/2} is a valid argument of both erfcx and dawsn: no guarding needed
    theta = lax.rsqrt(2.0 * jnp.abs(psi))
    return theta * jnp.where(psi > 0, _SQRT_PI * _erfcx_pos(theta), 2.0 * dawsn(theta))


@_A_closed.defjvp
def _A_closed_jvp(primals, tangents):
    (psi,), (dpsi,) = primals, tangents
    A = _A_closed(psi)
    t = 0.5 / psi
    return A, -t * ((1.0 + 2.0 * t) * A - 2.0 * t) * dpsi


def gaussian_averages(psi, which=("A",)):
    """Evaluate the requested averages among ``"A", "Phi2", "Psi2", "Psi4"`` at ``psi`` (any real).

    ``"Am1"`` and ``"Phi2m1"`` give A − 1 and Φ₂ − 1 to full relative accuracy as ψ → 0 (the
    integrands of the F functions). Returns a tuple in the order of ``which``. Exact at ``psi = 0``
    (1, 1, 1, 3; 0, 0).
    """
    psi = jnp.asarray(psi)
    small = jnp.abs(psi) < PSI_SWITCH
    psi_ser = jnp.where(small, psi, 0.0)
    psi_cf = jnp.where(small, 1.0, psi)
    A_cf = _A_closed(psi_cf)
    t = 0.5 / psi_cf
    closed = {}

    def cf(name):
        if name not in closed:
            if name == "A":
                closed[name] = A_cf
            elif name == "Am1":
                closed[name] = A_cf - 1.0
            elif name == "Phi2m1":
                closed[name] = 2.0 * t * (1.0 - A_cf) - 1.0
            elif name == "Phi2":
                closed[name] = 2.0 * t * (1.0 - A_cf)
            elif name == "Psi2":
                closed[name] = t * ((1.0 + 2.0 * t) * A_cf - 2.0 * t)
            elif name == "Psi4":
                closed[name] = 4.0 * t**2 * (1.0 + t) - 2.0 * t**2 * (3.0 + 2.0 * t) * A_cf
            else:
                raise ValueError(f"unknown Gaussian average {name!r}")
        return closed[name]

    x = -psi_ser

    def series(name):
        if name in ("Am1", "Phi2m1"):
            return x * _horner(_SERIES[name], x)
        return _horner(_SERIES[name], x)

    return tuple(jnp.where(small, series(n), cf(n)) for n in which)


def A_fn(psi):
    r""":math:`A(\psi) = \langle 1/(1+\psi\xi^2)\rangle` (principal value for :math:`\psi<0`)."""
    return gaussian_averages(psi, ("A",))[0]


def Phi2_fn(psi):
    r""":math:`\Phi_2(\psi) = \langle \xi^2/(1+\psi\xi^2)\rangle = (1-A)/\psi`."""
    return gaussian_averages(psi, ("Phi2",))[0]


def Psi2_fn(psi):
    r""":math:`\Psi_2(\psi) = -A'(\psi)`."""
    return gaussian_averages(psi, ("Psi2",))[0]


def Psi4_fn(psi):
    r""":math:`\Psi_4(\psi) = -\Phi_2'(\psi)`."""
    return gaussian_averages(psi, ("Psi4",))[0]


_E_SWITCH = 1e-4


def sigma_kernel(w, z):
    r"""Kernel :math:`\sigma(w) = (2/z)(1 - e^{-zw/2}) = w\,E(zw/2)`, :math:`E(x) = -\mathrm{expm1}(-x)/x`.

    Exact (and smooth in ``z`` to every order) at ``z = 0`` where :math:`\sigma = w`; valid for
    negative ``z`` too (the impurity's mapped drag can be negative), where :math:`\sigma` grows.
    """
    x = 0.5 * z * w
    small = jnp.abs(x) < _E_SWITCH
    xs = jnp.where(small, 1.0, x)
    xt = jnp.where(small, x, 0.0)
    E = jnp.where(small, 1.0 - xt / 2.0 + xt**2 / 6.0 - xt**3 / 24.0, -jnp.expm1(-xs) / xs)
    return w * E
