"""jaxcouette: differentiable JAX solver for the nonlinear Couette flow of a dilute granular gas
and of a granular impurity in it (BGK-type kinetic model with drag of Vega Reyes, Garzó & Santos).

Public entry points:

* special functions: :func:`F0m`, :func:`F1m` (characteristic functions F_{0,m}, F_{1,m}),
  :func:`heat_flux_integrals`; quadrature levels in :mod:`jaxcouette.quadrature`;
* gas: :func:`solve_gas`, :func:`gas_a2`, :func:`threshold_shear`, :func:`critical_point`,
  :func:`zeta_over_nu`;
* impurity: :func:`solve_impurity`;
* fitting: :mod:`jaxcouette.fit`; simulation: :mod:`jaxcouette.dsmc`.

Importing jaxcouette does not change JAX's configuration. The theory needs float64: enable it
with ``jax.config.update("jax_enable_x64", True)``; public functions raise
:class:`PrecisionError` otherwise (see :func:`allow_float32`).
"""
from ._config import PrecisionError, allow_float32
from .ffunctions import F0m, F1m, heat_flux_integrals
from .gas import GasSolution, critical_point, gas_a2, solve_gas, threshold_shear, threshold_slope
from .presets import GK, VISCOSITY, CollisionModel, CustomModel, impurity_rates, zeta_over_nu
from .quadrature import LEVELS, GaussLaguerre, LogTrapezoid

__version__ = "0.1.0"

__all__ = [
    "F0m",
    "F1m",
    "heat_flux_integrals",
    "solve_gas",
    "GasSolution",
    "gas_a2",
    "threshold_shear",
    "threshold_slope",
    "critical_point",
    "zeta_over_nu",
    "impurity_rates",
    "CollisionModel",
    "CustomModel",
    "GK",
    "VISCOSITY",
    "LogTrapezoid",
    "GaussLaguerre",
    "LEVELS",
    "PrecisionError",
    "allow_float32",
]


def __getattr__(name):
    # heavy optional submodules are imported on first use
    import importlib

    if name in ("dsmc", "fit", "cli"):
        return importlib.import_module(f".{name}", __name__)
    if name in ("solve_impurity", "ImpuritySolution"):
        mod = importlib.import_module(".impurity", __name__)
        return getattr(mod, name)
    raise AttributeError(f"module 'jaxcouette' has no attribute {name!r}")
