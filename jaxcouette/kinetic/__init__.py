r"""Deterministic kinetic solver of the whole Couette channel (issue 26; docs/kinetic.md).

The kinetic model that the DSMC simulates (docs/theory.md §1, :class:`jaxcouette.dsmc.BGKDrag`) —
gas BGK relaxation at ν = n T^{1/2} with drag ζ = z ν, tracer species relaxing at β(χ)ν2 towards
f12 with drag z1(χ)ν2 in the gas's fields — solved in the finite channel between diffuse walls
(a temperature and an x-velocity per wall), Knudsen layers included, with no noise:

* :func:`solve_couette` (the keywords of :func:`jaxcouette.dsmc.run_couette`) →
  :class:`KineticResult` (the field names of :class:`jaxcouette.dsmc.Measurement`, with
  ``<name>_err`` a discretisation-error estimate; profiles; distributions at any plane);
* :class:`Discretisation` (cells, velocity nodes, tolerances) and the presets :data:`FAST`,
  :data:`DEFAULT`, :data:`FINE`;
* :func:`bulk_observables`: (a, γ, χ) at given wall speeds as a jit-able function of (α, α12, μ,
  ω, U_w, T_w) with implicit derivatives — the model a fit can use.

Method (docs/kinetic.md): Chu-reduced distributions g = ∫f dv_z, h = ∫v_z² f dv_z on a (v_x, v_y)
grid designed for the problem; conservative finite-volume drag; second-order upwind in y with
diffuse walls (zero net mass flux exactly); the steady state by Anderson-accelerated sweeps;
derivatives by the implicit-function theorem (adjoint/tangent GMRES solves of the fixed point).
Needs ``jax_enable_x64``.
"""
from .grid import VelocityGrid, velocity_grid
from .iterate import IterationInfo, anderson, fixed_point
from .observables import bulk_observables, design_for
from .result import PROFILE_COLUMNS, TRACER_PROFILE_COLUMNS, KineticResult
from .settings import DEFAULT, FAST, FINE, Discretisation, walls_from_keywords
from .solve import solve_couette

__all__ = ["solve_couette", "KineticResult", "Discretisation", "DEFAULT", "FAST", "FINE", "bulk_observables",
           "design_for", "VelocityGrid", "velocity_grid", "anderson", "fixed_point", "IterationInfo",
           "walls_from_keywords", "PROFILE_COLUMNS", "TRACER_PROFILE_COLUMNS"]
