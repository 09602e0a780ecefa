r"""Inverse fitting: model parameters from measured Couette data, with errors in the shear rate.

Measured bulk data (all dimensionless): shear rates :math:`a_i \pm \sigma_{a,i}`, the gas curvature
:math:`\gamma_i \pm \sigma_{\gamma,i}` and/or the impurity temperature ratio
:math:`\chi_i = T_1/T_2 \pm \sigma_{\chi,i}`, with optional covariances between them (a DSMC run
measures a, γ and χ from the same time blocks). :func:`fit_restitution` estimates any subset of
:math:`\theta \subset \{\alpha, \alpha_{12}, \mu, \omega, z\}` (``PARAMS``) by maximum likelihood.

Likelihood (errors in a: the errors-in-variables model)
--------------------------------------------------------
Write :math:`y_i` for the observed vector (γ_i and/or χ_i), :math:`g(\xi;\theta)` for the theory
(:func:`~jaxcouette.solve_gas`, :func:`~jaxcouette.solve_impurity`) at the *true* shear rate
:math:`\xi_i`, and :math:`C_i` for the covariance of the measurement errors of
:math:`(a_i, y_i)`. For Gaussian errors the exact likelihood has the true shear rates as
nuisance parameters,

.. math::

    -2\ln L = \sum_i d_i^T C_i^{-1} d_i, \qquad d_i = (a_i - \xi_i,\; y_i - g(\xi_i;\theta)).

Each :math:`\xi_i` is profiled out: linearising :math:`g` about an expansion point
:math:`\xi_i` (slope :math:`v_i = \partial g/\partial a` at the current parameters) the minimum
over the true shear rate is, in closed form,

.. math::

    \chi^2_i = \tilde r_i^T S_i^{-1}\tilde r_i,\qquad
    \tilde r_i = y_i - g(\xi_i) - v_i (a_i - \xi_i),\qquad
    S_i = C_{yy,i} + \sigma_{a,i}^2 v_i v_i^T - v_i c_{ay,i}^T - c_{ay,i} v_i^T,

the joint covariance of the γ and χ residuals, which are correlated through the common error of
a (and through :math:`c_{ay} = \mathrm{cov}(a, y)`). With ``errors_in_a="effective"`` the
expansion point is the measured :math:`\xi_i = a_i`: this is the *effective-variance* method
:math:`\sigma_{\rm eff}^2 = \sigma_\gamma^2 + (d\gamma/da)^2\sigma_a^2 - 2(d\gamma/da)\,
\mathrm{cov}(a,\gamma)`. With ``errors_in_a="profile"`` (default) the expansion point is moved to
the foot of the profile, :math:`\xi_i \leftarrow a_i + (\sigma_a^2 v_i - c_{ay,i})^T S_i^{-1}
\tilde r_i` (Gauss–Newton, ``foot_iterations`` times, default 2), which makes
:math:`\chi^2_i` the exact profile of the errors-in-variables likelihood. In both, the slope is
evaluated at the current parameters in every iteration (never frozen): the θ-dependence of
:math:`S_i` through :math:`v_i` is what makes the estimating equation unbiased to first order
in :math:`\sigma_a^2` (a frozen slope biases it), and no :math:`\ln\det S` term belongs in the
objective (it is the profile of a likelihood whose covariance C does not depend on θ).
Which to use: the profile is exact for this model; the two differ by
:math:`O(\sigma_a^2\, d^2g/da^2)` per point, which at 1 % errors in a is a few 1e-3 of a standard
error (``benchmarks/fit_coverage.py`` measures it). Neither is exactly consistent as the number of
shear rates grows at fixed per-point noise (the effective variance has the residual bias
:math:`-\tfrac12 g''\sigma_a^2`; the profile has the Neyman–Scott bias of a growing number of
nuisance parameters, of the same order); both are consistent as the per-point errors shrink (longer
runs), and both give intervals that cover at the noise levels of DSMC data (the coverage tests).
Without ``a_err`` the two coincide with ordinary weighted least squares at the measured a.

The slope is a central difference of the solver, evaluated in the same vectorised call as
:math:`g` (points :math:`\xi, \xi \pm h`, :math:`h = 10^{-4}\xi`; one-sided next to
:math:`a_c`): its error, ~1e-8 relative (truncation :math:`h^2 g'''/6`, rounding 1e-12/h), moves χ²
by ~1e-8 relative; the tests check it against the implicit derivative ``jax.jvp`` of the
solver. A nested forward-mode derivative inside the parameter Jacobian gives the same numbers
but doubled the compilation time of the fitting program.

Missing covariances are zero (said in :attr:`FitResult.notes`); without any uncertainties the
weights are 1 and the covariance is scaled by :math:`\chi^2/(n-p)` (``scale_covariance``).

Points on the γ < 0 branch (principal-value continuation)
---------------------------------------------------------
There the theory carries its intrinsic ambiguity :math:`A_i` (``GasSolution.ambiguity`` =
|Im P_zz/p| / |F_00|, docs/theory.md §6; 0 for γ >= 0). Rule (``ambiguity="inflate"``, default): the
theory values of such a point get a model standard error :math:`A_i|g(\xi_i)|` (relative error
equal to the ambiguity ratio, for γ and χ alike), added to :math:`S_i`. The model error is
evaluated at a reference parameter set held fixed during a minimisation (first the initial
guess, then the estimate; the fit is repeated until the estimate no longer moves,
iteratively reweighted) — a θ-dependent variance inside one minimisation would bias it towards
parameters that inflate the errors. Points whose ambiguity at the estimate exceeds
``max_ambiguity`` (default 0.25; the continuation is O(1) ambiguous near a_c) are refused with a
``ValueError`` naming them. ``FitResult.ambiguity`` lists :math:`A_i` at the estimate.

Identifiability
---------------
The gas depends on the parameters only through :math:`z = \zeta/\nu`: γ data determine z and
nothing else. ``params=("z",)`` fits it directly, model-free; ``params=("alpha",)`` fits
:math:`\alpha` through the preset's :math:`z = \rho(1-\alpha)/2` (``model=``), so α from gas data
is only as good as the assumed normalisation ρ of the collision frequency ("gk" vs "viscosity"
give different α for the same data); α and ρ are not separable from gas data alone, and
``params=("alpha", "z")`` is refused. χ data add what the gas cannot see: the impurity laws
β(χ), z₁(χ) depend on α through (1+α) and on α₁₂, μ, ω directly, so χ(a) at a known z constrains
α (hence ρ) and α₁₂ — given γ and χ data, the α fitted from γ alone and from γ + χ agreeing is a
test of the preset. Size of the effect (``benchmarks/fit_coverage.py``, α = α₁₂ = 0.5, μ = 2, five
χ with σ = 0.005 at a = 0.9 … 1.8, z known): ∂χ/∂α at fixed z is −1.3 … −1.7, so χ fixes α, hence
ρ = 2z/(1 − α), to ±0.0015 (ρ ± 0.003: "gk" ρ = 1 and "viscosity" ρ = 5/3 are far apart) when α₁₂
is known; with α₁₂ free too, ∂χ/∂α₁₂ is only 0.04 … 0.07 and the two are 95 % correlated
(α ± 0.005, α₁₂ ± 0.12). With χ data, ``"z"`` may replace ``"alpha"`` for a preset model
(α = 1 − 2z/ρ).

Intervals
---------
Standard errors from the Fisher (Gauss–Newton) matrix :math:`(J^TJ)^{-1}` of the whitened
residuals at the optimum, mapped from the optimisation variables to θ. Profile-likelihood
intervals (``intervals=True``): for each fitted parameter the two values where the χ² minimised
over the other parameters (and the nuisance shear rates) exceeds the minimum by
:math:`\Delta = \Phi^{-1}((1+\text{level})/2)^2` (1 for ``level=0.6827``); they are asymmetric
where the likelihood is, invariant under reparametrisation and stop at a parameter bound when the
likelihood does not rise enough before it (then the bound is reported). Goodness of fit:
χ², degrees of freedom (observed values − fitted parameters; each point's a measurement and its
nuisance shear rate cancel), p-value, whitened residuals (:attr:`FitResult.residuals`, Σ = χ²)
and per-observable pulls :math:`\tilde r_{ij}/\sqrt{S_{i,jj}}` (:attr:`FitResult.pulls`).

Algorithm
---------
Optimisation variables q: logistic :math:`\theta = lo + (hi-lo)\sigma(q)` for α, α₁₂ (and z
with χ data: α ∈ (0, 1)), :math:`\theta = e^q` for μ, ω and the gas-only z. One compiled,
pure program (:func:`jaxcouette.fit.solve.fit_program`) runs a ``lax.while_loop`` of
Levenberg–Marquardt steps :math:`\delta = -(J^TJ + \lambda\,\mathrm{diag}J^TJ)^{-1}J^Tr` for many
*members* at once (the datasets of a batch, or the trials of the profile-interval searches; a leading
axis, nothing ``vmap``-ped), optionally preceded by ``adam_steps`` :func:`optax.adam` steps on χ²,
accepted while they lower it (off by default: on the benchmark fit they were 18 of its 24
evaluations and saved none). Trials with non-finite residuals (e.g. a point below :math:`a_c` of the
trial parameters, where the theory has no solution) are rejected like steps that raise χ².
Convergence: :math:`\max|\delta_{GN}| \le` ``xtol`` or the predicted decrease :math:`\le` ``ftol`` · χ².

One evaluation (:mod:`jaxcouette.fit.likelihood`): the roots (γ, and χ for the impurity) at the
3n shear rates ξ − h, ξ, ξ + h by the solvers' own safeguarded Newton iterations, continued from the
roots of the last accepted point (:func:`jaxcouette.gas.gamma_root`,
:func:`jaxcouette.impurity.chi_root`: the same roots, in one or two steps), while the expansion points
take their foot iterations; then the whitened residuals at the final ξ *with those roots given*,
and their Jacobian along the F fitted directions only, from the implicit-function theorem at the
roots (one linearisation of the gas equation and one of the χ equation, with F + 1 tangents each:
no iteration is differentiated, no derivative of a derivative is formed). The critical point
(γ_c, a_c) is computed only when a point lies below a_th, once per evaluation; the ambiguity of
γ < 0 points once per minimisation, at its end. Members that have finished stop costing work: the
running ones are gathered to the front and evaluated chunk by chunk, finished chunks skipped.

What is compiled: which parameters are free, their bounds, fixed values, all tolerances, the
errors-in-a method, the model error, which members run — and the collision-frequency preset (its
ρ; :class:`jaxcouette.models.Laws`) — are *data* of the program, not constants. The number of points
is padded to a power of two (at least 8) and the members to a power of two with room for the
2·F interval searches of every dataset (:func:`~jaxcouette.fit.api.member_bucket`), so one program
per data kind (gas / impurity), number of fitted parameters F and point bucket serves every fit,
every preset, the first evaluation at the initial guess (the domain check and the first warm start),
the reweighting passes and all the trials of the profile intervals (:mod:`jaxcouette.fit.intervals`:
the secant search on the host, each round one call of the same program). A
:class:`~jaxcouette.models.CustomModel` compiles a program of its own. The program is kept traced on
disk (:mod:`jaxcouette.programs`) and compiled in the compilation cache (:mod:`jaxcouette.cache`),
so a fresh process neither traces nor compiles it again.

Modules: :mod:`~jaxcouette.fit.data` (FitData, adapters), :mod:`~jaxcouette.fit.likelihood`,
:mod:`~jaxcouette.fit.solve` (the optimiser), :mod:`~jaxcouette.fit.intervals`,
:mod:`~jaxcouette.fit.plot`, :mod:`~jaxcouette.fit.api` (the entry points and FitResult).
"""
from __future__ import annotations

from .api import FitResult, fit_restitution, fit_restitution_batch
from .data import MEASUREMENT_FIELDS, OBSERVABLES, PARAMS, FitData
from .likelihood import likelihood
from .plot import model_curves, plot_fit

__all__ = ["FitData", "FitResult", "fit_restitution", "fit_restitution_batch", "model_curves", "plot_fit", "PARAMS",
           "MEASUREMENT_FIELDS", "OBSERVABLES", "likelihood"]
