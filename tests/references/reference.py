r"""Independent references for validating jaxcouette: 30-digit mpmath and "the obvious SciPy script".

Nothing here calls jaxcouette's numerics: every function is written again from the formulas of the
theory (docs/theory.md §2, §4, §5.2, §7.3), so that agreement is evidence and not a tautology.

* **mpmath** (``*_mp``, default 30 digits): the Gaussian averages from their closed forms
  (erfc for ψ > 0, erfi for ψ < 0, the asymptotic series for |ψ| < 1e-5), the F functions by adaptive
  tanh-sinh quadrature with breakpoints at the scales of the integrand (w = 0.25, 1, 4, 16, 64 and
  multiples of (2|y|)^{-1/2}, docs/theory.md §8.2), γ(a) and χ(a) by secant root finding on the trace
  condition.
* **SciPy** (``*_sp``): what a careful researcher writes without jaxcouette — the same stable
  erfcx/Dawson/series bracket, ``scipy.integrate.quad`` with breakpoints (epsabs 1e-14, epsrel 1e-11),
  ``scipy.optimize.brentq`` for γ(a) and χ(a). The benchmark against SciPy times exactly these.

The impurity laws β(χ), z₁(χ), τ(χ) are those of the collision-model family of docs/theory.md §2, labelled by
ρ = (8√π/3)/K (``rho=1``: preset "gk", ``rho=5/3``: "viscosity").

Needs the ``test`` extra (``pip install jaxcouette[test]``: mpmath, scipy). Not part of the
package: the tests import it as ``reference`` (tests/conftest.py puts this directory on ``sys.path``),
the benchmarks likewise (benchmarks/common.py), and it runs as a plain module file (the SciPy variant
of benchmarks/first_result.py).
"""
from __future__ import annotations

import functools
import math

__all__ = [
    "DPS",
    "averages_mp",
    "F_mp",
    "a2_mp",
    "gamma_mp",
    "rates_mp",
    "chi_mp",
    "gas_rheology_mp",
    "impurity_rheology_mp",
    "averages_sp",
    "F_sp",
    "a2_sp",
    "critical_sp",
    "gamma_sp",
    "chi_sp",
]

DPS = 30


def _mp():
    import mpmath

    return mpmath


# ============================================================================ mpmath (30 digits)
def _A_mp(psi):
    mp = _mp()
    if psi == 0:
        return mp.mpf(1)
    if abs(psi) < mp.mpf("1e-5"):
        # asymptotic series (2k-1)!! (-psi)^k; 14 terms give < 1e-50 here
        return mp.fsum(mp.fac2(2 * k - 1) * (-psi) ** k for k in range(14))
    if psi > 0:
        th = 1 / mp.sqrt(2 * psi)
        return mp.sqrt(mp.pi) * th * mp.exp(th**2) * mp.erfc(th)
    th = 1 / mp.sqrt(-2 * psi)
    return mp.sqrt(mp.pi) * th * mp.exp(-(th**2)) * mp.erfi(th)


def averages_mp(psi):
    """(A, Φ₂, Ψ₂, Ψ₄)(ψ) as floats, from the closed forms at 60 digits (series for |ψ| < 1e-12)."""
    mp = _mp()
    with mp.workdps(60):
        psi = mp.mpf(psi)
        if abs(psi) < mp.mpf("1e-12"):
            def ser(f):
                return sum(f(k) * (-psi) ** k for k in range(6))

            vals = (ser(lambda k: mp.fac2(2 * k - 1)), ser(lambda k: mp.fac2(2 * k + 1)),
                    ser(lambda k: (k + 1) * mp.fac2(2 * k + 1)), ser(lambda k: (k + 1) * mp.fac2(2 * k + 3)))
            return tuple(float(v) for v in vals)
        A = _A_mp(psi)
        Phi2 = (1 - A) / psi
        Psi2 = (A - Phi2) / (2 * psi)
        Psi4 = (Phi2 - Psi2) / psi
        return float(A), float(Phi2), float(Psi2), float(Psi4)


def _sigma_mp(w, z):
    mp = _mp()
    if z == 0:
        return w
    return -2 / z * mp.expm1(-z * w / 2)


def F_mp(k, m, y, z, *, dps=DPS):
    r""":math:`F_{k,m}(y, z)` (k = 0: A, k = 1: Φ₂) as an mpf at ``dps`` digits (y, z may be mpf)."""
    mp = _mp()
    with mp.workdps(dps):
        y = mp.mpf(y)
        z = mp.mpf(z)
        b = 1 + z

        def g(w):
            psi = y * _sigma_mp(w, z) ** 2
            if psi == 0:
                return mp.mpf(0)
            if abs(psi) < mp.mpf("1e-5"):
                c = (lambda j: mp.fac2(2 * j - 1)) if k == 0 else (lambda j: mp.fac2(2 * j + 1))
                # the constant term cancels against the -1: sum from j = 1
                val_m1 = mp.fsum(c(j) * (-psi) ** j for j in range(1, 14))
            else:
                A = _A_mp(psi)
                val_m1 = (A if k == 0 else (1 - A) / psi) - 1
            return mp.exp(-b * w) * w**m * val_m1

        pts = {mp.mpf(0), mp.mpf("0.25"), mp.mpf(1), mp.mpf(4), mp.mpf(16), mp.mpf(64)}
        if y != 0:
            w0 = 1 / mp.sqrt(2 * abs(y))
            for f in (0.1, 0.3, 1, 3, 10):
                if w0 * f < 64:
                    pts.add(w0 * f)
        return mp.quad(g, sorted(pts) + [mp.inf])


@functools.lru_cache(maxsize=None)
def _F_float(k, m, y, z):
    return float(F_mp(k, m, y, z))


def F_float_mp(k, m, y, z):
    """:func:`F_mp` rounded to a float (cached)."""
    return _F_float(k, m, float(y), float(z))


def a2_mp(gamma, z):
    r""":math:`a^2(\gamma; z)` of the trace condition (docs/theory.md §5.2) at 30 digits."""
    mp = _mp()
    with mp.workdps(DPS):
        g, z = mp.mpf(gamma), mp.mpf(z)
        num = 3 * z / (1 + z) - 2 * F_mp(0, 0, g, z) - F_mp(1, 0, g, z)
        return num / (2 / (1 + z) ** 3 + F_mp(1, 2, g, z))


def gamma_mp(a, z, guess):
    """γ(a) at 30 digits: secant iteration on a²(γ; z) − a² from ``guess`` (selects the branch root)."""
    mp = _mp()
    with mp.workdps(DPS):
        a2 = mp.mpf(a) ** 2
        g0 = mp.mpf(guess)
        g1 = g0 * (1 + mp.mpf("1e-7")) + mp.mpf("1e-12")
        return mp.findroot(lambda g: a2_mp(g, z) - a2, (g0, g1), solver="secant", tol=mp.mpf(10) ** -(DPS - 4))


def rates_mp(chi, *, alpha, alpha12, mass_ratio, size_ratio=1, rho=1):
    """(β, z₁, τ) of the collision-model family ρ (docs/theory.md §2) at 30 digits."""
    mp = _mp()
    with mp.workdps(DPS):
        chi, al, al12 = mp.mpf(chi), mp.mpf(alpha), mp.mpf(alpha12)
        mu, om, rho = mp.mpf(mass_ratio), mp.mpf(size_ratio), mp.mpf(rho)
        size = ((1 + om) / 2) ** 2
        speed = mp.sqrt((1 + chi / mu) / 2)
        beta = (1 + al12) / (1 + al) * size * speed
        z1_gk = (1 - al12**2) / (1 + al) * size * speed * (1 + mu / chi) / (1 + mu) ** 2
        tau = ((1 + mu**2) * chi + 2 * mu) / (1 + mu) ** 2
        z1 = rho * z1_gk + (rho - 1) * beta * 2 * mu * (1 - 1 / chi) / (1 + mu) ** 2
        return beta, z1, tau


def chi_mp(a, gamma, guess, *, alpha, alpha12, mass_ratio, size_ratio=1, rho=1):
    """χ(a) at 30 digits: secant on R(ln χ) = χ/τ − Λ(ã, γ̃, z̃) (docs/theory.md §7.3) from ``guess``."""
    mp = _mp()
    with mp.workdps(DPS):
        a, g = mp.mpf(a), mp.mpf(gamma)
        mu = mp.mpf(mass_ratio)

        def r(lc):
            chi = mp.exp(lc)
            beta, z1, tau = rates_mp(chi, alpha=alpha, alpha12=alpha12, mass_ratio=mass_ratio,
                                     size_ratio=size_ratio, rho=rho)
            at, zt, gt = a / beta, z1 / beta, tau * g / (mu * beta**2)
            lam = 1 / (1 + zt) + mp.mpf(2) / 3 * at**2 / (1 + zt) ** 3 + (
                2 * F_mp(0, 0, gt, zt) + F_mp(1, 0, gt, zt) + at**2 * F_mp(1, 2, gt, zt)) / 3
            return chi / tau - lam

        l0 = mp.log(mp.mpf(guess))
        lc = mp.findroot(r, (l0, l0 + mp.mpf("1e-7")), solver="secant", tol=mp.mpf(10) ** -(DPS - 4))
        return mp.exp(lc)


def gas_rheology_mp(gamma, a, z):
    """η*, N, M (docs/theory.md §5.1) at (γ, a, z), 30 digits, as a dict of mpf."""
    mp = _mp()
    with mp.workdps(DPS):
        g, a, z = mp.mpf(gamma), mp.mpf(a), mp.mpf(z)
        b = 1 + z
        F00, F10, F11, F12 = F_mp(0, 0, g, z), F_mp(1, 0, g, z), F_mp(1, 1, g, z), F_mp(1, 2, g, z)
        M = F00 - F10
        return {"eta": 1 / b**2 + F11, "N": M + a**2 * (2 / b**3 + F12), "M": M}


def impurity_rheology_mp(chi, gamma, a, *, alpha, alpha12, mass_ratio, size_ratio=1, rho=1):
    """η₁*, N₁, M₁ (docs/theory.md §7.2) at the impurity state χ on the gas state (a, γ), 30 digits."""
    mp = _mp()
    with mp.workdps(DPS):
        beta, z1, tau = rates_mp(chi, alpha=alpha, alpha12=alpha12, mass_ratio=mass_ratio,
                                 size_ratio=size_ratio, rho=rho)
        a, g, chi, mu = mp.mpf(a), mp.mpf(gamma), mp.mpf(chi), mp.mpf(mass_ratio)
        at, zt, gt = a / beta, z1 / beta, tau * g / (mu * beta**2)
        r = gas_rheology_mp(gt, at, zt)
        return {"eta1": tau * r["eta"] / (chi * beta), "N1": tau / chi * r["N"], "M1": tau / chi * r["M"]}


# ============================================================================ SciPy script
_PSI_S = 0.01
_NSER = 25


def _dfact(n):
    out = 1.0
    while n > 1:
        out *= n
        n -= 2
    return out


_SER_A = [_dfact(2 * k - 1) for k in range(_NSER)][::-1]
_SER_P = [_dfact(2 * k + 1) for k in range(_NSER)][::-1]
_QKW = dict(epsabs=1e-14, epsrel=1e-11, limit=200)


def averages_sp(psi):
    """(A, Φ₂)(ψ) in float64: 25-term series for |ψ| < 0.01, erfcx / Dawson closed forms otherwise."""
    from scipy import special

    if abs(psi) < _PSI_S:
        x = -psi
        a = p = 0.0
        for ca, cp in zip(_SER_A, _SER_P):
            a = a * x + ca
            p = p * x + cp
        return a, p
    if psi > 0:
        th = 1.0 / math.sqrt(2.0 * psi)
        A = math.sqrt(math.pi) * th * float(special.erfcx(th))
    else:
        th = 1.0 / math.sqrt(-2.0 * psi)
        A = 2.0 * th * float(special.dawsn(th))
    return A, (1.0 - A) / psi


def _sigma_sp(w, z):
    return w if z == 0 else -(2.0 / z) * math.expm1(-0.5 * z * w)


def F_sp(k, m, y, z):
    r""":math:`F_{k,m}(y, z)` by ``scipy.integrate.quad`` on [0, 64] (breakpoints 0.25, 1, 4, 16) + tail."""
    import numpy as np
    from scipy import integrate

    if y == 0:
        return 0.0
    b = 1.0 + z

    def g(w):
        A, P = averages_sp(y * _sigma_sp(w, z) ** 2)
        return math.exp(-b * w) * w**m * ((A if k == 0 else P) - 1.0)

    head = integrate.quad(g, 0.0, 64.0, points=[0.25, 1.0, 4.0, 16.0], **_QKW)[0]
    tail = integrate.quad(g, 64.0, np.inf, **_QKW)[0]
    return head + tail


def a2_sp(gamma, z):
    """a²(γ; z) from three :func:`F_sp`."""
    num = 3.0 * z / (1.0 + z) - 2.0 * F_sp(0, 0, gamma, z) - F_sp(1, 0, gamma, z)
    return num / (2.0 / (1.0 + z) ** 3 + F_sp(1, 2, gamma, z))


@functools.lru_cache(maxsize=None)
def critical_sp(z):
    """(γ_c, a_c) of the γ < 0 branch: scan a²(γ) down from 0 to its first rise (or zero), then
    ``scipy.optimize.minimize_scalar`` (bounded) or ``brentq`` on the zero (z < z*)."""
    from scipy import optimize

    if z == 0:
        return 0.0, 0.0
    grid = [-1e-4 * (3000.0) ** (i / 60) for i in range(61)]  # -1e-4 ... -0.3
    prev_g, prev = 0.0, 1.5 * z * (1 + z) ** 2
    for i, g in enumerate(grid):
        v = a2_sp(g, z)
        if v <= 0:
            g0 = optimize.brentq(lambda x: a2_sp(x, z), g, prev_g, xtol=1e-16, rtol=1e-14)
            return g0, 0.0
        if v > prev:
            lo, hi = g, grid[i - 2] if i >= 2 else 0.0
            r = optimize.minimize_scalar(lambda x: a2_sp(x, z), bounds=(lo, hi), method="bounded",
                                         options={"xatol": 1e-12})
            return float(r.x), math.sqrt(max(float(r.fun), 0.0))
        prev_g, prev = g, v
    return grid[-1], 0.0


def gamma_sp(a, z, *, gamma_c=None):
    """γ(a) by ``brentq`` on a²(γ) − a² (both branches; ``gamma_c`` from :func:`critical_sp` if not given)."""
    from scipy import optimize

    a2 = a * a
    ath2 = 1.5 * z * (1.0 + z) ** 2
    if a2 == ath2:
        return 0.0
    f = lambda g: a2_sp(g, z) - a2
    if a2 > ath2:
        hi = max((a2 - ath2) / 3.0, 1e-3)
        for _ in range(60):
            if f(hi) >= 0:
                break
            hi *= 2.0
        lo = 0.0
    else:
        gc, ac = critical_sp(z) if gamma_c is None else (gamma_c, None)
        if ac is not None and a < ac:
            return math.nan
        lo, hi = gamma_c if gamma_c is not None else gc, 0.0
        if f(lo) > 0:
            return math.nan
    return optimize.brentq(f, lo, hi, xtol=1e-17, rtol=1e-15, maxiter=200)


def chi_sp(a, z, *, alpha, alpha12, mass_ratio, size_ratio=1.0, rho=1.0, gamma=None, gamma_c=None,
           bracket=(1e-3, 1e3)):
    """χ(a): gas γ by :func:`gamma_sp`, then ``brentq`` on R(ln χ) over ``bracket`` (docs/theory.md §7.3)."""
    from scipy import optimize

    g = gamma_sp(a, z, gamma_c=gamma_c) if gamma is None else gamma
    if not math.isfinite(g):
        return math.nan
    mu = mass_ratio
    size = ((1.0 + size_ratio) / 2.0) ** 2

    def r(lc):
        chi = math.exp(lc)
        speed = math.sqrt((1.0 + chi / mu) / 2.0)
        beta = (1.0 + alpha12) / (1.0 + alpha) * size * speed
        z1 = (1.0 - alpha12**2) / (1.0 + alpha) * size * speed * (1.0 + mu / chi) / (1.0 + mu) ** 2
        z1 = rho * z1 + (rho - 1.0) * beta * 2.0 * mu * (1.0 - 1.0 / chi) / (1.0 + mu) ** 2
        tau = ((1.0 + mu**2) * chi + 2.0 * mu) / (1.0 + mu) ** 2
        at, zt, gt = a / beta, z1 / beta, tau * g / (mu * beta**2)
        if 1.0 + zt <= 1e-12:
            return -math.inf
        lam = (1.0 / (1.0 + zt) + (2.0 / 3.0) * at**2 / (1.0 + zt) ** 3
               + (2.0 * F_sp(0, 0, gt, zt) + F_sp(1, 0, gt, zt) + at**2 * F_sp(1, 2, gt, zt)) / 3.0)
        return chi / tau - lam

    lo, hi = math.log(bracket[0]), math.log(bracket[1])
    return math.exp(optimize.brentq(r, lo, hi, xtol=1e-15, rtol=1e-15))
