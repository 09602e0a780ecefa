"""Fill the caches once per machine: :func:`warm_up` (``jaxcouette warmup``).

A first answer in a fresh process is fast when its programs are in the compilation cache
(:mod:`jaxcouette.cache`) and traced in the program store (:mod:`jaxcouette.programs`); the first
process on a machine pays for compiling them. ``warm_up`` builds the programs a researcher meets
first — the concrete γ(a), χ(a) solves and the fitting programs of the common data kinds — so that
later processes only load them. It computes nothing else; running it again finds everything cached.
"""
from __future__ import annotations

import time

import numpy as np

__all__ = ["warm_up", "WARM_FITS"]

#: (data kind, fitted parameters, number of points): the fitting programs built by :func:`warm_up`
#: (one per kind, number of fitted parameters and point bucket: 8 and 16 points cover 1-16 points)
WARM_FITS = (("gas", ("alpha",), 8), ("gas", ("alpha",), 16),
             ("impurity", ("alpha",), 8), ("impurity", ("alpha",), 16),
             ("impurity", ("alpha", "alpha12"), 8), ("impurity", ("alpha", "alpha12"), 16))


def warm_up(fits=None, *, progress=print):
    """Build (compile or load) the solve programs and the fitting programs ``fits`` (default
    :data:`WARM_FITS`); returns ``[(what, seconds)]``. The caches must be on (the default)."""
    import jaxcouette as jc

    from .api import fit_restitution
    from .data import FitData

    out = []

    def step(what, fn):
        t0 = time.perf_counter()
        fn()
        dt = time.perf_counter() - t0
        out.append((what, dt))
        if progress:
            progress(f"[warmup] {what}: {dt:.1f} s")

    step("gamma(a), chi(a) solves", lambda: (jc.solve_gas(1.2, alpha=0.5),
                                             jc.solve_impurity(np.linspace(0.9, 1.8, 10), alpha=0.5, mass_ratio=2.0)))
    for kind, params, n in (WARM_FITS if fits is None else fits):
        a = np.linspace(0.9, 1.8, n)
        s = jc.solve_impurity(a, alpha=0.5, mass_ratio=2.0)
        g, c = np.asarray(s.gas.gamma), np.asarray(s.chi)
        d = dict(a=a, a_err=0.01 * a, gamma=g, gamma_err=0.005 * np.abs(g))
        if kind == "impurity":
            d.update(chi=c, chi_err=0.003 * c, mass_ratio=2.0)
        step(f"fit of {n} {kind} points, params {params}", lambda: fit_restitution(FitData(**d), params=params))
    return out
