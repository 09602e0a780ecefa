r"""Generate the reference values of ``tests/test_distribution.py`` (``REF``): the velocity marginals of the
bulk solution by quadratures independent of :mod:`jaxcouette.distribution`.

Run: ``python tests/references/make_distribution_references.py`` (prints ``REF`` as Python; about a minute
on one core) or ``... --check`` (recomputes and compares with the ``REF`` stored in the test file: every
value to 1e-12 relative, γ to 1e-13; exit status 1 otherwise).

States (α = 0.5): "gk" a = 1.0614 (z = (1−α)/2 = 0.25, the B2-like state of docs/theory.md §9.5),
"viscosity" a = 1.5 (z = (5/6)(1−α)); γ(a) from ``reference.gamma_mp`` (tests/references/reference.py) (30-digit mpmath
quadrature of the F functions, secant on the trace condition, started from the SciPy root
``reference.gamma_sp`` (tests/references/reference.py)). At the plane of extremal temperature (ŝ = 0), with
r(w) = (2/z)(e^{zw/2} − 1), σ(w) = (2/z)(1 − e^{−zw/2}), ψ = γσ², D = 1 − γr²c_y² (docs/distribution.md §1):

* **φ_y**: ``mpmath.quad`` at 25 digits of

  .. math:: \varphi_y(c) = \int_0^{w^*} \frac{e^{-(1-z/2)w}}{\sqrt{2\pi}\,D^{3/2}}
            \exp\Big(-\frac{e^{zw}c^2}{2D}\Big)dw,

  breakpoints at w = 0.1, 1, 10 and (for c ≠ 0) 0.5, 0.9, 0.99, 0.999 of the cut w* = (2/z)
  ln(1 + z r*/2), r* = 1/(γ^{1/2}|c|), where the integrand vanishes with all its derivatives;
* **φ_z**: ``scipy.integrate.quad`` (relative 1e-13) over w of the η_y-integral in closed form — given
  (w, η_y), c_z is Gaussian with variance e^{−zw}/(1 + ψη_y²), and with λ = 1 + ψc²e^{zw}, κ = ψ/λ,

  .. math:: \varphi_z(c) = \int_0^\infty e^{-w}\,\frac{e^{zw/2}e^{-c^2e^{zw}/2}}{\sqrt{2\pi\lambda}}
            \,\langle(1+\kappa\xi^2)^{1/2}\rangle\,dw, \qquad
            \langle(1+\kappa\xi^2)^{1/2}\rangle = \frac{(k_{0e} + k_{1e})(1/4\kappa)}{2(2\pi\kappa)^{1/2}}

  (ξ standard normal; k0e, k1e the exponentially scaled Bessel K functions);
* **φ_x**: nested ``scipy.integrate.quad`` (relative 1e-12): inner over η_y of the Gaussian density of
  c_x given (w, η_y) — mean −awη_y e^{−zw/2}/(1 + ψη_y²)^{1/2}, variance e^{−zw}/(1 + ψη_y²) — times the
  normal density of η_y; outer over w with e^{−w}, split at the support edge w_e where
  (a/γ^{1/2}) B(zw/2) = |c|, B(x) = x/(eˣ − 1) (brentq), at which the inner integrand's support ends.

Nothing here calls jaxcouette's distribution code; only γ comes from tests/references/reference.py.
"""
import math
import pathlib
import sys
import time

import mpmath as mp
import numpy as np
import scipy.integrate as si
import scipy.optimize as so
import scipy.special as ss

import reference as ref  # tests/references/reference.py (this directory)

ALPHA = 0.5
STATES = {"gk": 1.0614, "viscosity": 1.5}
Z = {"gk": (1 - ALPHA) / 2, "viscosity": 5.0 / 6.0 * (1 - ALPHA)}
MP_Z = {"gk": (1 - mp.mpf(ALPHA)) / 2, "viscosity": mp.mpf(5) / 6 * (1 - mp.mpf(ALPHA))}
CY = [0.0, 0.5, 1.5, 3.0, 5.0]
C = [0.5, 2.0, 4.0]


def gamma_of(model):
    a = STATES[model]
    g0 = ref.gamma_sp(a, Z[model])
    with mp.workdps(ref.DPS):
        return ref.gamma_mp(a, MP_Z[model], g0)


def phi_y(c, a, z, gamma, dps=25):
    with mp.workdps(dps):
        z, g, c = mp.mpf(z), mp.mpf(gamma), mp.mpf(c)

        def f(w):
            r = 2 / z * mp.expm1(z * w / 2)
            D = 1 - g * r * r * c * c
            if D <= 0:
                return mp.mpf(0)
            return mp.exp(-(1 - z / 2) * w - mp.exp(z * w) * c * c / (2 * D)) / (mp.sqrt(2 * mp.pi) * D ** 1.5)

        if c == 0:
            return mp.quad(f, [0, 0.1, 1, 10, mp.inf])
        rstar = 1 / (mp.sqrt(g) * abs(c))
        wstar = 2 / z * mp.log1p(z * rstar / 2)
        pts = sorted({mp.mpf(0)} | {mp.mpf(x) for x in (0.1, 1, 10) if x < wstar}
                     | {wstar * q for q in (0.5, 0.9, 0.99, 0.999)} | {wstar})
        return mp.quad(f, pts)


def sigma(w, z):
    return -2.0 / z * math.expm1(-z * w / 2)


def sqrt_avg(kappa):
    """⟨(1+κξ²)^{1/2}⟩ over a standard normal ξ (closed form; series for small κ)."""
    if kappa < 1e-4:
        return 1 + kappa / 2 - 3 * kappa ** 2 / 8 + 15 * kappa ** 3 / 16
    x = 1 / (4 * kappa)
    return (ss.k0e(x) + ss.k1e(x)) / (2 * math.sqrt(2 * math.pi * kappa))


def phi_z(c, a, z, gamma):
    def f(w):
        if z * w > 600 or w > 700:  # e^{-w} and e^{-c² e^{zw}/2}: nothing left
            return 0.0
        psi = gamma * sigma(w, z) ** 2
        e = math.exp(z * w)
        lam = 1 + psi * c * c * e
        return math.exp(-w + z * w / 2 - c * c * e / 2) / math.sqrt(2 * math.pi * lam) * sqrt_avg(psi / lam)

    return si.quad(f, 0, np.inf, epsabs=0, epsrel=1e-13, limit=500)[0]


def phi_x(c, a, z, gamma):
    def inner(w):
        if w > 700:
            return 0.0
        psi = gamma * sigma(w, z) ** 2
        s = math.exp(-z * w / 2)

        def g(eta):
            q = 1 + psi * eta * eta
            mu = -a * w * eta * s / math.sqrt(q)
            var = s * s / q
            return math.exp(-eta * eta / 2 - (c - mu) ** 2 / (2 * var)) / (2 * math.pi * math.sqrt(var))

        # the integrand peaks where the conditional mean meets c: split there (and at 0)
        return si.quad(g, -np.inf, 0, epsabs=0, epsrel=1e-13, limit=500)[0] + \
            si.quad(g, 0, np.inf, epsabs=0, epsrel=1e-13, limit=500)[0]

    edge = abs(c) * math.sqrt(gamma) / a  # B(z w_e/2) = |c| γ^{1/2}/a, B decreasing from 1
    pts = [0.0]
    if 0 < edge < 1:
        x = so.brentq(lambda x: x / math.expm1(x) - edge, 1e-12, 200.0, xtol=1e-15, rtol=1e-15)
        pts.append(2 * x / z)
    total = 0.0
    for lo, hi in zip(pts, pts[1:] + [np.inf]):
        total += si.quad(lambda w: math.exp(-w) * inner(w), lo, hi, epsabs=0, epsrel=1e-12, limit=500)[0]
    return total


def make():
    out = {}
    for model in STATES:
        a, z = STATES[model], Z[model]
        g = gamma_of(model)
        gf = float(g)
        out[model] = dict(gamma=gf, cy=list(CY), phi_y=[mp.nstr(phi_y(c, a, z, g), 20) for c in CY], c=list(C),
                          phi_z=[phi_z(c, a, z, gf) for c in C], phi_x=[phi_x(c, a, z, gf) for c in C])
    return out


def stored():
    """REF of tests/test_distribution.py, read from its source (the test module is not imported)."""
    import ast

    src = (pathlib.Path(__file__).resolve().parents[1] / "test_distribution.py").read_text()
    node = next(n for n in ast.parse(src).body if isinstance(n, ast.Assign) and getattr(n.targets[0], "id", "") == "REF")
    tree = ast.Expression(node.value)
    # REF is a dict of dict(...) calls: evaluate it with dict as the only name
    return eval(compile(tree, "REF", "eval"), {"dict": dict})


def main(argv):
    t0 = time.time()
    new = make()
    if "--check" in argv:
        old = stored()
        worst = 0.0
        for model, r in old.items():
            n = new[model]
            worst_g = abs(n["gamma"] / r["gamma"] - 1)
            assert worst_g < 1e-13, (model, "gamma", n["gamma"], r["gamma"])
            for key in ("phi_y", "phi_z", "phi_x"):
                for x, y in zip(n[key], r[key]):
                    rel = abs(float(x) / float(y) - 1)
                    worst = max(worst, rel)
                    print(f"{model:9s} {key} {float(x):.17g} stored {float(y):.17g} rel {rel:.1e}")
        print(f"largest relative difference {worst:.1e} ({time.time() - t0:.0f} s)")
        return 0 if worst < 1e-12 else 1
    print("REF = {")
    for model, r in new.items():
        print(f'    "{model}": dict(gamma={r["gamma"]!r},')
        print(f'               cy={r["cy"]},')
        print(f'               phi_y=[{", ".join(r["phi_y"])}],')
        print(f'               c={r["c"]},')
        print(f'               phi_z={[float(x) for x in r["phi_z"]]},')
        print(f'               phi_x={[float(x) for x in r["phi_x"]]}),')
    print("}")
    print(f"# {time.time() - t0:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
