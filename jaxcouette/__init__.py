"""jaxcouette: differentiable JAX solver for the nonlinear Couette flow of a dilute granular gas
and of a granular impurity in it (BGK-type kinetic model with drag of Vega Reyes, Garzó & Santos).

Public entry points (one per job; every result is a NamedTuple pytree):

* characteristic functions: :func:`F0m`, :func:`F1m`, :func:`heat_flux_integrals`; quadrature
  levels in :mod:`jaxcouette.quadrature`;
* gas: :func:`solve_gas` → :class:`GasSolution`; :func:`gas_a2`, :func:`gas_rheology`,
  :func:`threshold_shear`, :func:`threshold_slope`, :func:`critical_point` → :class:`CriticalPoint`;
* impurity: :func:`solve_impurity` → :class:`ImpuritySolution`; :func:`impurity_rates`,
  :func:`impurity_residual`;
* collision models: :func:`zeta_over_nu`, :class:`CollisionModel`, :class:`CustomModel`;
* the physical system as one value: :class:`System` (gas α or z, model; :class:`Tracer` species),
  accepted as ``system=`` by every entry point above (and the DSMC, fit, CLI ``--system``);
  :func:`theory_at` — every gas and impurity field at a system, in its shapes;
* why a point failed: :class:`Result`;
* fitting: :mod:`jaxcouette.fit`; simulation: :mod:`jaxcouette.dsmc`; internals worth seeing:
  :mod:`jaxcouette.diagnostics` (independent mpmath/SciPy references for the tests and benchmarks:
  ``tests/references/reference.py``, not part of the package).

The same parameter names everywhere: ``alpha=`` or ``z=`` (with ``model=``) for the gas,
``alpha12=``, ``mass_ratio=``, ``size_ratio=`` for the impurity; keyword-only where a function
takes more than one; or ``system=`` in their place (one rule: a keyword given beside it must
equal the system's value, else ValueError naming both).

Importing jaxcouette does not change JAX's configuration. The theory needs float64: enable it
with ``jax.config.update("jax_enable_x64", True)``; public functions raise
:class:`PrecisionError` otherwise (see :func:`allow_float32`).
"""
from ._version import __version__

from ._config import PrecisionError, allow_float32
from .critical import CriticalPoint, critical_point, threshold_shear, threshold_slope
from .distribution import velocity_density, velocity_distribution, velocity_marginal
from .ffunctions import F0m, F1m, HeatFluxIntegrals, heat_flux_integrals
from .gas import GasRheology, GasSolution, gas_a2, gas_rheology, solve_gas
from .impurity import ImpuritySolution, impurity_residual, solve_impurity
from .metadata import run_metadata
from .models import GK, VISCOSITY, CollisionModel, CustomModel, ImpurityRates
from .quadrature import LEVELS, GaussLaguerre, LogTrapezoid
from .rates import impurity_rates, zeta_over_nu
from .result import Result
from .system import System, Tracer
from .theory import SystemTheory, theory_at

__all__ = [
    "F0m",
    "F1m",
    "HeatFluxIntegrals",
    "heat_flux_integrals",
    "solve_gas",
    "GasSolution",
    "gas_a2",
    "gas_rheology",
    "GasRheology",
    "threshold_shear",
    "threshold_slope",
    "critical_point",
    "CriticalPoint",
    "solve_impurity",
    "ImpuritySolution",
    "impurity_residual",
    "impurity_rates",
    "ImpurityRates",
    "zeta_over_nu",
    "CollisionModel",
    "CustomModel",
    "GK",
    "VISCOSITY",
    "Result",
    "LogTrapezoid",
    "GaussLaguerre",
    "LEVELS",
    "PrecisionError",
    "allow_float32",
    "run_metadata",
    "velocity_marginal",
    "velocity_distribution",
    "velocity_density",
    "System",
    "Tracer",
    "theory_at",
    "SystemTheory",
]


def __getattr__(name):
    # submodules with heavier imports (optax, matplotlib, the simulator) load on first use
    import importlib

    if name in ("dsmc", "fit", "cli", "figures", "diagnostics", "sweep", "comparison", "plotting", "programs"):
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'jaxcouette' has no attribute {name!r}")
