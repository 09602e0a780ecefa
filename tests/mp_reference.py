"""High-precision (mpmath) references computed in the tests themselves.

F_{k,m}(y, z) by adaptive tanh-sinh quadrature at 30 digits with breakpoints at the scales of the
integrand (THEORY §8.2): w = 0.25, 1, 4, 16, 64 and multiples of (2|y|)^{-1/2}. The Gaussian
averages use the erfc form for psi > 0 and the Dawson form for psi < 0 (THEORY §4.1).
"""
from __future__ import annotations

import functools

import mpmath as mp

DPS = 30


def _A(psi):
    if psi == 0:
        return mp.mpf(1)
    if abs(psi) < mp.mpf("1e-5"):
        # asymptotic series: terms (2k-1)!! psi^k, 14 terms give < 1e-50 here
        return mp.fsum(mp.fac2(2 * k - 1) * (-psi) ** k for k in range(14))
    if psi > 0:
        th = 1 / mp.sqrt(2 * psi)
        return mp.sqrt(mp.pi) * th * mp.exp(th**2) * mp.erfc(th)
    th = 1 / mp.sqrt(-2 * psi)
    return mp.sqrt(mp.pi) * th * mp.exp(-(th**2)) * mp.erfi(th)


def averages(psi):
    """(A, Phi2, Psi2, Psi4) at psi, from the closed forms evaluated at 30+ digits."""
    with mp.workdps(60):
        psi = mp.mpf(psi)
        if abs(psi) < mp.mpf("1e-12"):
            # series: A ~ sum (2k-1)!! (-psi)^k, etc.
            def ser(f):
                return sum(f(k) * (-psi) ** k for k in range(6))

            return tuple(
                float(v)
                for v in (
                    ser(lambda k: mp.fac2(2 * k - 1)),
                    ser(lambda k: mp.fac2(2 * k + 1)),
                    ser(lambda k: (k + 1) * mp.fac2(2 * k + 1)),
                    ser(lambda k: (k + 1) * mp.fac2(2 * k + 3)),
                )
            )
        A = _A(psi)
        Phi2 = (1 - A) / psi
        Psi2 = (A - Phi2) / (2 * psi)
        Psi4 = (Phi2 - Psi2) / psi
        return float(A), float(Phi2), float(Psi2), float(Psi4)


def _sigma(w, z):
    if z == 0:
        return w
    return 2 / z * (1 - mp.exp(-z * w / 2))


@functools.lru_cache(maxsize=None)
def F(k, m, y, z):
    """F_{k,m}(y, z) (k = 0: A, k = 1: Phi2) to ~25 digits, returned as float."""
    return float(F_mp(k, m, y, z))


def F_mp(k, m, y, z):
    """F_{k,m}(y, z) as an mpf at DPS digits (y, z may be mpf: used inside mpmath root finding)."""
    with mp.workdps(DPS):
        y = mp.mpf(y)
        z = mp.mpf(z)
        b = 1 + z

        def g(w):
            psi = y * _sigma(w, z) ** 2
            if psi == 0:
                return mp.mpf(0)
            if abs(psi) < mp.mpf("1e-5"):
                c = (lambda j: mp.fac2(2 * j - 1)) if k == 0 else (lambda j: mp.fac2(2 * j + 1))
                val = mp.fsum(c(j) * (-psi) ** j for j in range(14))
            else:
                A = _A(psi)
                val = A if k == 0 else (1 - A) / psi
            return mp.exp(-b * w) * w**m * (val - 1)

        pts = {mp.mpf(0), mp.mpf("0.25"), mp.mpf(1), mp.mpf(4), mp.mpf(16), mp.mpf(64)}
        if y != 0:
            w0 = 1 / mp.sqrt(2 * abs(y))
            for f in (0.1, 0.3, 1, 3, 10):
                if w0 * f < 64:
                    pts.add(w0 * f)
        pts = sorted(pts) + [mp.inf]
        return mp.quad(g, pts)
