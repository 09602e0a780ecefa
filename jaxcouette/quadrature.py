r"""Fixed quadrature rules for the :math:`w` integrals, as small frozen strategy objects.

Every integral of the theory has the form :math:`\int_0^\infty dw\, e^{-bw} f(w)` with
:math:`b = 1+z` (F functions) or :math:`b = 1+3z/2` (heat flux). With :math:`x = bw` it becomes
:math:`b^{-1}\int_0^\infty e^{-x} f(x/b)\,dx`, and a rule supplies nodes :math:`x_i` and weights
:math:`W_i` (the :math:`e^{-x}` folded in) such that :math:`\int_0^\infty e^{-x} g(x)\,dx \approx \sum_i W_i g(x_i)`.
The nodes are numpy constants embedded in the traced program (no callbacks), so every rule
composes with ``jit``, ``vmap`` and ``grad``; rules are hashable and act as static arguments.

* :class:`LogTrapezoid` (default): :math:`x = e^u`, uniform trapezoid in :math:`u \in [-14, \ln 70]`.
  The integrands are :math:`C^\infty` but not analytic at :math:`w = 0`, so Gauss–Laguerre converges
  only algebraically; in :math:`u` they are analytic in a strip (half-width ≈ π/2 for y > 0, π/4 for
  y < 0) and the trapezoid converges geometrically. Truncation errors ≈ |y| e^{-42} and e^{-70}.
* :class:`GaussLaguerre`: kept for comparison (see ``benchmarks/accuracy_vs_time.py``).

Named levels (measured maximal relative errors of F_{0,m}, F_{1,m}, m = 0..4, against 30-digit
mpmath over y ∈ [-0.05, 10], z ∈ [0, 3]; see the README table and the benchmark):
``"fast"`` (64 nodes), ``"default"`` (128), ``"precise"`` (192).
"""
from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

__all__ = ["LogTrapezoid", "GaussLaguerre", "LEVELS", "get_rule"]


@dataclasses.dataclass(frozen=True)
class LogTrapezoid:
    """Trapezoid rule in ``u = ln x`` on ``[u_min, u_max]`` with ``n`` nodes."""

    n: int = 128
    u_min: float = -14.0
    u_max: float = math.log(70.0)

    def __post_init__(self):
        if not isinstance(self.n, (int, np.integer)) or self.n < 8:
            raise ValueError(f"LogTrapezoid.n must be an integer >= 8, got {self.n!r}")
        if not self.u_min < self.u_max:
            raise ValueError("LogTrapezoid needs u_min < u_max")

    @property
    def x_min(self) -> float:
        """Lower end of the rule in x (integrands that vanish slower than x^2 need a tail term)."""
        return math.exp(self.u_min)

    def nodes(self):
        return _log_trapezoid_nodes(int(self.n), float(self.u_min), float(self.u_max))


@dataclasses.dataclass(frozen=True)
class GaussLaguerre:
    """Gauss–Laguerre rule with ``n`` nodes (weight e^{-x} built in)."""

    n: int = 64

    def __post_init__(self):
        if not isinstance(self.n, (int, np.integer)) or not 2 <= self.n <= 400:
            raise ValueError(f"GaussLaguerre.n must be an integer in [2, 400], got {self.n!r}")

    x_min = 0.0

    def nodes(self):
        return _gauss_laguerre_nodes(int(self.n))


@functools.lru_cache(maxsize=None)
def _log_trapezoid_nodes(n, u_min, u_max):
    u = np.linspace(u_min, u_max, n)
    # the step from the interval, not as u[1] - u[0]: that difference of two O(14) numbers carries
    # a relative error ~1e-14, which scaled every integral by the same factor
    h = (u_max - u_min) / (n - 1)
    x = np.exp(u)
    W = h * x * np.exp(-x)
    W[0] *= 0.5
    W[-1] *= 0.5
    x.setflags(write=False)
    W.setflags(write=False)
    return x, W


@functools.lru_cache(maxsize=None)
def _gauss_laguerre_nodes(n):
    x, W = np.polynomial.laguerre.laggauss(n)
    x.setflags(write=False)
    W.setflags(write=False)
    return x, W


LEVELS = {
    "fast": LogTrapezoid(64),
    "default": LogTrapezoid(128),
    "precise": LogTrapezoid(192),
}


def get_rule(rule):
    """Resolve ``rule``: a level name, a node count (log-trapezoid), or a rule object."""
    if isinstance(rule, str):
        if rule not in LEVELS:
            raise ValueError(f"rule must be one of {sorted(LEVELS)}, an int node count or a rule object; got {rule!r}")
        return LEVELS[rule]
    if isinstance(rule, (int, np.integer)) and not isinstance(rule, bool):
        return LogTrapezoid(int(rule))
    if isinstance(rule, (LogTrapezoid, GaussLaguerre)) or hasattr(rule, "nodes"):
        return rule
    raise ValueError(f"rule must be one of {sorted(LEVELS)}, an int node count or a rule object; got {rule!r}")
