r"""The collision laws of a model evaluated (checked public entry points; the laws themselves are
:mod:`jaxcouette.models`): the gas ratio :math:`z = \zeta_2/\nu_2` and the impurity laws
:math:`(\beta, z_1, \tau)` at a temperature ratio χ (docs/theory.md §2). Both take ``system=``
(:class:`~jaxcouette.System`) in place of the keywords (one rule: :func:`jaxcouette.system.resolve`).
"""
from __future__ import annotations

import jax.numpy as jnp

from ._validate import check_real
from .models import get_model
from .system import resolve, with_species_axis

__all__ = ["zeta_over_nu", "impurity_rates"]


def zeta_over_nu(alpha=None, *, model=None, system=None):
    r"""Gas cooling rate over collision frequency, :math:`z = \zeta_2/\nu_2 = \rho(1-\alpha)/2`.

    ``"gk"`` (default model): :math:`z = (1-\alpha)/2`; ``"viscosity"``: :math:`z = (5/6)(1-\alpha)`.
    ``alpha`` must lie in (0, 1] (checked on concrete values; NaN outside under ``jit``).
    ``system``: a :class:`~jaxcouette.System` in place of ``alpha`` and ``model`` (a system given
    by z returns its z).
    """
    kw = resolve(system, "zeta_over_nu", alpha=alpha, model=model)
    if system is not None and system.alpha is None:
        return jnp.asarray(system.z, dtype=float)
    alpha = kw["alpha"]
    m = get_model(kw["model"])
    check_real("alpha", alpha, 0.0, 1.0, lo_open=True)
    alpha = jnp.asarray(alpha, dtype=float)
    return jnp.where((alpha > 0) & (alpha <= 1), m.z(alpha), jnp.nan)


def impurity_rates(chi, *, alpha=None, alpha12=None, mass_ratio=None, size_ratio=None, model=None, system=None):
    r"""The impurity laws :class:`~jaxcouette.models.ImpurityRates` :math:`(\beta, z_1, \tau)` of the
    chosen model at :math:`\chi = T_1/T_2` (docs/theory.md §2); ``alpha12`` defaults to ``alpha``,
    ``size_ratio`` to 1, ``model`` to ``"gk"``. Inputs broadcast. ``system``: a
    :class:`~jaxcouette.System` with tracers in place of the keywords (several tracers: a trailing
    species axis, ``chi.shape + (n_tracers,)``)."""
    kw = resolve(system, "impurity_rates", require=("alpha", "tracers"), alpha=alpha, alpha12=alpha12,
                 mass_ratio=mass_ratio, size_ratio=size_ratio, model=model)
    chi = with_species_axis(system, chi)
    alpha, mass_ratio, size_ratio = kw["alpha"], kw["mass_ratio"], kw["size_ratio"]
    m = get_model(kw["model"])
    alpha12 = alpha if kw["alpha12"] is None else kw["alpha12"]
    check_real("chi", chi, 0.0, None, lo_open=True)
    check_real("alpha", alpha, 0.0, 1.0, lo_open=True)
    check_real("alpha12", alpha12, 0.0, 1.0, lo_open=True)
    check_real("mass_ratio", mass_ratio, 0.0, None, lo_open=True)
    check_real("size_ratio", size_ratio, 0.0, None, lo_open=True)
    f = lambda v: jnp.asarray(v, dtype=float)  # noqa: E731
    return m.rates(f(chi), alpha=f(alpha), alpha12=f(alpha12), mass_ratio=f(mass_ratio), size_ratio=f(size_ratio))
