r"""The theory at a system: every gas field and every impurity field at shear rate(s) a, in the
:class:`~jaxcouette.System`'s shapes — the one place that turns a System into solver calls
(:meth:`System.theory`, the DSMC's ``compare_with_theory``, the sweep tables and figures, the fit's
curves use it).

* gas: :func:`~jaxcouette.solve_gas` at the system's α (or z) and model (fields of ``a``'s shape);
* impurity (a system with tracers): :func:`~jaxcouette.solve_impurity` at α, and per species α12,
  μ = m1/m2, ω = d1/d2 — a scalar tracer gives fields of ``a``'s shape, several tracers
  ``a.shape + (n_tracers,)`` (the numpy rule of :mod:`jaxcouette.system`).

All values are dimensionless, as in the solvers (docs/theory.md §5–§7); with ``errors="nan"``
(default) points without a solution are NaN with their ``result`` code.
"""
from __future__ import annotations

from typing import NamedTuple, Optional

import numpy as np

from .gas import GasSolution, solve_gas
from .impurity import ImpuritySolution, solve_impurity
from .system import System, register_theory

__all__ = ["SystemTheory", "theory_at"]


class SystemTheory(NamedTuple):
    """The theory at a system (a pair: ``gas, impurity = theory_at(a, system=s)``).

    Attributes:
        gas: :class:`~jaxcouette.GasSolution` (the shape of ``a``).
        impurity: :class:`~jaxcouette.ImpuritySolution` of the tracers (the system's shapes), None
            without tracers.
    """

    gas: GasSolution
    impurity: Optional[ImpuritySolution]

    def fields(self) -> dict:
        """Every float field by name: the gas's (``gamma``, ``eta``, ``N``, ``M``, ``Pyy``, ``kappa``,
        ``phi``, ``a_th``, ``a_c``, ...) and the impurity's (``chi``, ``eta1``, ``N1``, ``M1``,
        ``Pyy1``, ``kappa1``, ``phi1``, ...), as numpy arrays (the names are distinct; the
        ``result`` codes stay on :attr:`gas` and :attr:`impurity`)."""
        out = {k: np.asarray(v) for k, v in self.gas._asdict().items() if k not in ("result", "converged")}
        if self.impurity is not None:
            out.update({k: np.asarray(v) for k, v in self.impurity._asdict().items()
                        if k not in ("gas", "result", "converged")})
        return out


def _stack(systems, a):
    """One System, or the keyword arrays of several (one per entry of ``a``'s leading axis: an
    ensemble) of one model and one tracer layout: (gas keywords, impurity keywords or None)."""
    if isinstance(systems, System):
        s = systems
        gas = {"alpha": s.alpha} if s.alpha is not None else {"z": s.z}
        if not s.tracers:
            return dict(gas, model=s.model), None
        if s.alpha is None:
            raise ValueError("theory_at: the impurity laws need alpha (the system gives only z)")
        if s.scalar_tracer:
            t = s.tracers[0]
            return dict(gas, model=s.model), dict(alpha=s.alpha, alpha12=t.alpha12, mass_ratio=t.mass_ratio,
                                                  size_ratio=t.size_ratio, model=s.model)
        col = lambda k: np.asarray([getattr(t, k) for t in s.tracers])  # noqa: E731
        return dict(gas, model=s.model), dict(alpha=s.alpha, alpha12=col("alpha12"), mass_ratio=col("mass_ratio"),
                                              size_ratio=col("size_ratio"), model=s.model)
    systems = tuple(systems)
    if not systems or not all(isinstance(s, System) for s in systems):
        raise ValueError("theory_at: system must be a jaxcouette.System or a sequence of them (one per entry "
                         "of a's leading axis)")
    s0 = systems[0]
    for i, s in enumerate(systems[1:], 1):
        if (s.model, s.n_tracers, s.scalar_tracer, s.alpha is None) != (s0.model, s0.n_tracers, s0.scalar_tracer,
                                                                         s0.alpha is None):
            raise ValueError(f"theory_at: systems [0] and [{i}] differ in model, tracer layout or alpha/z "
                             "(a sequence of systems shares them; give one call per layout)")
    if np.ndim(a) < 1 or np.shape(a)[0] != len(systems):
        raise ValueError(f"theory_at: {len(systems)} systems need a's leading axis of that length, got shape "
                         f"{np.shape(a)}")
    lead = (len(systems),) + (1,) * (np.ndim(a) - 1)
    name = "alpha" if s0.alpha is not None else "z"
    gv = np.asarray([getattr(s, name) for s in systems], dtype=float).reshape(lead)
    gas = {name: gv, "model": s0.model}
    if not s0.tracers:
        return gas, None
    if name == "z":
        raise ValueError("theory_at: the impurity laws need alpha (the systems give only z)")
    if s0.scalar_tracer:
        col = lambda k: np.asarray([getattr(s.tracers[0], k) for s in systems]).reshape(lead)  # noqa: E731
        al = gv
    else:
        col = lambda k: np.asarray([[getattr(t, k) for t in s.tracers] for s in systems]).reshape(  # noqa: E731
            lead + (s0.n_tracers,))
        al = gv[..., None]
    return gas, dict(alpha=al, alpha12=col("alpha12"), mass_ratio=col("mass_ratio"), size_ratio=col("size_ratio"),
                     model=s0.model)


def theory_at(a, *, system, rule="default", errors="nan") -> SystemTheory:
    """The theory of ``system`` at shear rate(s) ``a``: :class:`SystemTheory` ``(gas, impurity)``.

    Args:
        a: reduced shear rate(s) a >= 0 (array-like).
        system: a :class:`~jaxcouette.System`; or a sequence of them, one per entry of ``a``'s
            leading axis (an ensemble, e.g. ``Measurement.systems``), sharing one model and one
            tracer layout (their values may differ).
        rule: quadrature accuracy; errors: ``"nan"`` (default: NaN and the ``result`` code where a
            point has no solution) or ``"raise"``, as in :func:`~jaxcouette.solve_gas`.

    Returns:
        :class:`SystemTheory`: ``gas`` of ``a``'s shape; ``impurity`` (None without tracers) of
        ``a``'s shape for a scalar tracer, ``a.shape + (n_tracers,)`` for several. Exactly the
        values of ``solve_gas`` / ``solve_impurity`` called with the system's keywords.
    """
    gas_kw, imp_kw = _stack(system, a)
    if isinstance(a, (int, float, list, tuple)):
        a = np.asarray(a, dtype=float)
    g = solve_gas(a, **gas_kw, rule=rule, errors=errors)
    if imp_kw is None:
        return SystemTheory(g, None)
    several = not (system if isinstance(system, System) else tuple(system)[0]).scalar_tracer
    imp = solve_impurity(a[..., None] if several else a, **imp_kw, rule=rule, errors=errors)
    return SystemTheory(g, imp)


register_theory(theory_at)
