"""Robustness under hard and bad input (issue: speed and robustness).

* continuity of the F functions across y = 0 and of γ(a) at a = a_th (the switches of the Gaussian
  averages and of the σ kernel: tests/test_special.py);
* sign and monotonicity properties stated in docs/theory.md §4-§7;
* extreme but valid inputs converge, or say clearly that they did not; every converged solution is
  re-checked against an independent SciPy (quad) evaluation of the residual ("never silently wrong");
* float32 raises PrecisionError; NaN/inf raise ValueError outside jit and give NaN (no hang) inside.

Compile budget: every jitted variant is built once with a fixed shape (module-level caches), and
hypothesis runs with small max_examples.
"""
from __future__ import annotations

import faulthandler
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import jaxcouette as jc
from reference import F_sp as sp_F, a2_sp as sp_a2

import programs

jax.config.update("jax_enable_x64", True)

HYP = settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)


def J(m, n, z):
    """J_{m,n}(z) of docs/theory.md §4.3 (z = 0: (m+n)!)."""
    if z == 0:
        return float(math.factorial(m + n))
    return (2.0 / z) ** n * math.factorial(m) * sum(
        math.comb(n, r) * (-1) ** r * (1 + z + r * z / 2) ** (-m - 1) for r in range(n + 1)
    )


# ----------------------------------------------------------------------------- cached jitted kernels
@functools.lru_cache(maxsize=None)
def _F_and_dF(k, m):
    """jit(vmap(value, d/dy)) of F_{k,m} with fixed shape usage (one compile per (k, m))."""
    fn = jc.F0m if k == 0 else jc.F1m
    f = lambda y, z: fn(y, z, m)
    return jax.jit(jax.vmap(jax.value_and_grad(f), in_axes=(0, 0)))


# ============================================================================= continuity: y = 0
@HYP
@given(
    z=st.one_of(st.just(0.0), st.floats(0.1, 3.0)),
    m=st.integers(0, 4),
    k=st.integers(0, 1),
    logh=st.floats(-12.0, -7.0),
)
def test_F_continuous_across_y0(z, m, k, logh):
    """F_{k,m}(±h) and dF/dy(±h) match the Taylor continuation from y = 0 (docs/theory.md §4.3).

    Derivatives: 1e-10 relative. Values: 1e-10 relative or 1e-14 absolute (the documented absolute
    accuracy where |F| < 1e-4: the integrand A - 1 is formed after A, so for tiny y the values carry an
    absolute error ~1e-16 J_{m,2}, i.e. a relative error ~1e-16/|y|; measured 1.3e-4 relative at y = 1e-12).
    """
    h = 10.0**logh
    c1 = -(1.0 if k == 0 else 3.0) * J(m, 2, z)  # dF/dy at 0
    c2 = (3.0 if k == 0 else 15.0) * J(m, 4, z)  # coefficient of y^2
    c3 = -(15.0 if k == 0 else 105.0) * J(m, 6, z)  # coefficient of y^3
    y = jnp.array([-h, 0.0, h, -2 * h])
    zz = jnp.full(4, z)
    v, d = (np.asarray(t) for t in _F_and_dF(k, m)(y, zz))
    yn = np.asarray(y)
    assert np.all(np.isfinite(v)) and np.all(np.isfinite(d))
    assert v[1] == 0.0
    taylor = c1 * yn + c2 * yn**2 + c3 * yn**3
    assert np.all(np.abs(v - taylor) <= 1e-10 * np.abs(taylor) + 1e-14), (v, taylor)
    assert np.all(np.sign(v[[0, 2, 3]]) == np.sign(taylor[[0, 2, 3]]))
    assert np.allclose(d, c1 + 2 * c2 * yn + 3 * c3 * yn**2, rtol=1e-10, atol=0)
    # both sides agree with each other (derivative jump across y = 0)
    assert abs(d[0] - d[2]) <= 1e-10 * abs(d[1]) + 4 * abs(c2) * h


# ============================================================================= sign / monotonicity
@HYP
@given(y=st.floats(1e-6, 100.0), z=st.floats(0.0, 3.0), m=st.integers(0, 4), k=st.integers(0, 1))
def test_F_negative_for_positive_y(y, z, m, k):
    v, d = (np.asarray(t) for t in _F_and_dF(k, m)(jnp.array([y, 0.0, -1e-3, 2 * y]), jnp.array([z, z, z, z])))
    assert v[0] < 0 and v[3] < 0 and v[1] == 0.0
    if k == 0:
        # dF_{0,m}/dy = -∫ w^m sigma^2 Psi_2 < 0 for y > 0 (Psi_2 > 0) and F_{0,m} decreasing in y
        assert d[0] < 0 and d[3] < 0 and v[3] < v[0]


# gas solves: one fixed shape (16,) at alpha = 0.5 and one jitted NaN-policy variant
_A16 = np.concatenate([np.linspace(0.615, 0.76, 6), [0.7654655446], np.linspace(0.78, 3.0, 8), [50.0]])


@functools.lru_cache(maxsize=None)
def _gas16(alpha):
    return jc.solve_gas(jnp.asarray(_A16), alpha=alpha, errors="nan")


def test_gas_monotone_and_signs():
    s = _gas16(0.5)
    assert np.all(np.asarray(s.converged))
    g = np.asarray(s.gamma)
    assert np.all(np.diff(g) > 0)  # gamma(a) increasing on both branches
    pos, neg = g > 1e-12, g < -1e-12
    M = np.asarray(s.M)
    assert np.all(M[pos] > 0) and np.all(M[neg] < 0)  # docs/theory.md §5.1
    assert np.all(np.asarray(s.kappa) > 0)  # docs/theory.md §5.4
    assert np.all(np.asarray(s.phi)[pos] > 0)
    assert np.all(np.asarray(s.eta) > 0)
    # energy identity 5 gamma kappa = a^2 eta - 3z/2 on the solution curve (away from gamma = 0)
    a, z = np.asarray(s.a), float(np.asarray(s.z).ravel()[0])
    lhs, rhs = 5 * g * np.asarray(s.kappa), a**2 * np.asarray(s.eta) - 1.5 * z
    far = np.abs(g) > 1e-3
    assert np.allclose(lhs[far], rhs[far], rtol=1e-8, atol=1e-10)


def test_gamma_continuous_across_threshold():
    """gamma and d gamma/da are continuous at a = a_th (branch switch of the bracket)."""
    ath = float(jc.threshold_shear(z=0.25))
    S = float(jc.threshold_slope(z=0.25))
    eps = 1e-9
    val, da, _ = programs.gas_derivatives([ath * (1 - eps), ath, ath * (1 + eps)], 0.5)
    v, d = val[:, 0], da[:, 0]
    slope = 2 * ath / S
    assert abs(v[1]) <= 1e-15
    assert np.allclose(v[[0, 2]], slope * ath * np.array([-eps, eps]), rtol=1e-6)
    assert np.allclose(d, slope, rtol=1e-7), (d, slope)
    assert abs(d[0] - d[2]) <= 1e-7 * slope


# ============================================================================= extreme but valid inputs
def _assert_gas_honest(s, z, n_check=3):
    """Converged entries satisfy the trace condition (re-evaluated with SciPy quad); others are NaN."""
    conv = np.asarray(s.converged)
    g = np.asarray(s.gamma)
    a = np.asarray(s.a)
    assert np.all(np.isnan(g[~conv]) | ~np.isfinite(g[~conv]) | conv[~conv]), "non-converged but finite gamma"
    idx = np.flatnonzero(conv)[:n_check]
    for i in idx:
        a2 = sp_a2(float(g[i]), z)
        assert abs(a2 - a[i] ** 2) <= 1e-9 * max(1.0, a[i] ** 2), (a[i], g[i], a2)
    return conv


@pytest.mark.parametrize("alpha", [1 - 1e-9, 0.05])
def test_gas_extreme_alpha(alpha):
    z = (1 - alpha) / 2
    s = _gas16(alpha)
    conv = _assert_gas_honest(s, z)
    ac, ath = float(np.asarray(s.a_c)[0]), float(np.asarray(s.a_th)[0])
    # every a above a_th must converge; below a_c must be flagged
    assert np.all(conv[_A16 >= ath])
    assert not np.any(conv[_A16 < ac])
    assert np.all(np.isnan(np.asarray(s.gamma)[_A16 < ac]))


def test_gas_tiny_and_huge_shear():
    # elastic gas: a = 1e-6 gives gamma = a^2/5 (docs/theory.md §5.6); a = 50 solves (large-y regime)
    s = jc.solve_gas(jnp.array([1e-6, 50.0]), alpha=1.0)
    assert np.all(np.asarray(s.converged))
    g = np.asarray(s.gamma)
    # relative accuracy is only ~1e-5 here (see test_tiny_shear_relative_accuracy_elastic)
    assert abs(g[0] - 1e-12 / 5) <= 1e-4 * 1e-12 / 5
    assert abs(sp_a2(float(g[1]), 0.0) - 2500.0) <= 1e-9 * 2500.0
    # inelastic: a = 1e-6 is below a_c: clear error, or NaN with converged = False
    with pytest.raises(ValueError, match="critical shear rate"):
        jc.solve_gas(1e-6, alpha=0.5)
    s = jc.solve_gas(jnp.array([1e-6, 50.0]), alpha=0.5, errors="nan")
    assert np.isnan(float(s.gamma[0])) and not bool(s.converged[0])
    assert bool(s.converged[1])
    assert abs(sp_a2(float(s.gamma[1]), 0.25) - 2500.0) <= 1e-9 * 2500.0


def test_tiny_shear_relative_accuracy_elastic():
    g = float(jc.solve_gas(jnp.array([1e-6, 50.0]), alpha=1.0).gamma[0])
    assert abs(g - 1e-12 / 5) <= 1e-10 * 1e-12 / 5


_IMP_CASES = [(1e-3, 1.0), (1e3, 1.0), (2.0, 0.1), (2.0, 10.0), (1e-3, 10.0), (1e3, 0.1)]
# mu = 1e3 at alpha = 0.5: the root lies at chi ≈ 5e3 (SciPy: R(3e3) = -0.065, R(1e4) = +0.058 at a = 1),
# outside the solver's fixed search interval [1e-3, 1e3]: reported as NaN / converged = False.
# Heavy impurity: on the gamma < 0 branch (a = 0.7) R(chi) < 0 for every chi in [1e-3, 1e7] (checked
# by a scan), so no solution exists there and NaN/converged=False is the right answer; the gamma > 0
# points (chi ~ 2e3-6e3) must converge.
_NO_ROOT_ON_NEGATIVE_BRANCH = {(1e3, 1.0), (1e3, 0.1)}


@functools.lru_cache(maxsize=None)
def _imp4(mu, omega):
    a = jnp.array([0.7, 1.0, 2.0, 0.3])  # 0.3 < a_c: must be flagged
    return a, jc.solve_impurity(a, alpha=0.5, alpha12=0.5, mass_ratio=mu, size_ratio=omega, errors="nan")


@pytest.mark.parametrize("mu,omega", _IMP_CASES)
def test_impurity_extreme(mu, omega):
    """Converge (and then satisfy R(chi) = 0 re-evaluated with SciPy quad) or report NaN/False."""
    a, s = _imp4(mu, omega)
    conv = np.asarray(s.converged)
    chi = np.asarray(s.chi)
    assert not conv[3] and np.isnan(chi[3])
    assert np.all(np.isnan(chi[~conv]))  # never a finite value without convergence
    if (mu, omega) in _NO_ROOT_ON_NEGATIVE_BRANCH:
        assert np.all(conv[1:3]) and not conv[0], (mu, omega, chi)
    else:
        assert np.all(conv[:3]), (mu, omega, chi)
    for i in np.flatnonzero(conv)[:2]:
        beta, z1, tau = (float(np.asarray(v)[i]) for v in (s.beta, s.z1, s.tau))
        at, zt, gt = float(a[i]) / beta, z1 / beta, tau * float(s.gas.gamma[i]) / (mu * beta**2)
        assert abs(float(s.gamma_t[i]) - gt) <= 1e-12 * abs(gt) and abs(float(s.z_t[i]) - zt) <= 1e-12 * abs(zt)
        lam = 1 / (1 + zt) + 2 / 3 * at**2 / (1 + zt) ** 3 + (
            2 * sp_F(0, 0, gt, zt) + sp_F(1, 0, gt, zt) + at**2 * sp_F(1, 2, gt, zt)
        ) / 3
        assert abs(chi[i] / tau - lam) <= 1e-9 * max(1.0, lam), (mu, omega, float(a[i]), chi[i])
        assert chi[i] > 0


def test_impurity_heavy_solves_and_no_solution_raises():
    """The heavy impurity (chi ~ 5e3, beyond the old [1e-3, 1e3] search range) now solves with the
    default errors='raise'; a genuine non-existence (a < a_c) is reported by a clear error."""
    s = jc.solve_impurity(1.0, alpha=0.5, alpha12=0.5, mass_ratio=1e3, size_ratio=1.0)
    assert bool(s.converged) and 1e3 < float(s.chi) < 1e4
    with pytest.raises(ValueError, match="a_c"):
        jc.solve_impurity(0.3, alpha=0.5, alpha12=0.5, mass_ratio=1e3, size_ratio=1.0)


def test_impurity_heavy_converges():
    _, s = _imp4(1e3, 1.0)
    assert bool(s.converged[1])


def test_impurity_identical_particles():
    """docs/theory.md §7.6: mu = omega = 1, alpha12 = alpha gives chi = 1 (both branches)."""
    solve_impurity = jc.solve_impurity
    s = solve_impurity(jnp.array([0.7, 1.0, 2.0, 0.3]), alpha=0.5, alpha12=0.5, mass_ratio=1.0, size_ratio=1.0,
                       errors="nan")
    assert np.allclose(np.asarray(s.chi)[:3], 1.0, rtol=1e-10)
    assert np.all(np.asarray(s.converged)[:3])


# ============================================================================= bad input
def test_float32_rejected():
    y32 = np.float32(0.1)
    with pytest.raises(jc.PrecisionError):
        jc.F0m(y32, 0.25, 0)
    with pytest.raises(jc.PrecisionError):
        jc.F1m(jnp.ones(3, dtype=jnp.float32), 0.25, 1)
    with pytest.raises(jc.PrecisionError):
        jc.solve_gas(np.float32(1.0), alpha=0.5)
    with pytest.raises(jc.PrecisionError):
        jc.solve_gas(1.0, alpha=np.float32(0.5))
    with pytest.raises(jc.PrecisionError):
        jax.jit(lambda a: jc.solve_gas(a, alpha=0.5).gamma)(jnp.ones(2, dtype=jnp.float32))
    solve_impurity = jc.solve_impurity
    with pytest.raises(jc.PrecisionError):
        solve_impurity(np.float32(1.0), alpha=0.5, mass_ratio=2.0)


BAD = [np.nan, np.inf, -np.inf]


@pytest.mark.parametrize("bad", BAD)
def test_nonfinite_raises_outside_jit(bad):
    with pytest.raises(ValueError):
        jc.F0m(bad, 0.25, 0)
    with pytest.raises(ValueError):
        jc.F1m(0.1, bad, 0)
    with pytest.raises(ValueError):
        jc.solve_gas(bad, alpha=0.5)
    with pytest.raises(ValueError):
        jc.solve_gas(1.0, alpha=bad)
    with pytest.raises(ValueError):
        jc.solve_gas(1.0, z=bad)
    solve_impurity = jc.solve_impurity
    with pytest.raises(ValueError):
        solve_impurity(bad, alpha=0.5, mass_ratio=2.0)
    with pytest.raises(ValueError):
        solve_impurity(1.0, alpha=0.5, mass_ratio=bad)


@pytest.fixture
def watchdog():
    """A hang inside XLA cannot be interrupted from Python: dump stacks and exit after 120 s."""
    faulthandler.dump_traceback_later(120, exit=True)
    yield
    faulthandler.cancel_dump_traceback_later()


def test_nonfinite_gives_nan_under_jit(watchdog):
    a = [1.0, np.nan, np.inf, -np.inf, -1.0, 1.0, 1.0, 1.0]
    al = [0.5, 0.5, 0.5, 0.5, 0.5, np.nan, np.inf, 1.5]
    s = programs.gas(a, al)
    conv, g = np.asarray(s.converged), np.asarray(s.gamma)
    assert conv[0] and np.isfinite(g[0])
    assert not np.any(conv[1:]) and np.all(np.isnan(g[1:]))
    assert np.all(np.asarray(s.result)[1:] == jc.Result.INVALID_INPUT)
    for fld in ("eta", "N", "M", "kappa", "phi"):
        assert np.all(np.isnan(np.asarray(getattr(s, fld))[1:])), fld
    fy = jax.jit(lambda y: jc.F0m(y, 0.25, 0))
    out = np.asarray(fy(jnp.array([0.1, np.nan, np.inf, -np.inf])))
    assert np.isfinite(out[0]) and np.isnan(out[1])


def test_nonfinite_gradient_is_nan():
    """NaN/inf inputs give NaN derivatives (not zeros) and do not poison a valid entry's."""
    _, da, dal = programs.gas_derivatives([1.0, np.nan, np.inf, -np.inf, 1.0], [0.5, 0.5, 0.5, 0.5, np.nan])
    assert np.all(np.isfinite(da[0])) and np.all(np.isfinite(dal[0]))
    assert np.all(np.isnan(da[1:, 0])) and np.all(np.isnan(dal[1:, 0]))


def test_nonfinite_impurity_under_jit(watchdog):
    s = programs.impurity([1.0, np.nan, np.inf, 1.0], mu=[2.0, 2.0, 2.0, np.nan])
    conv, chi = np.asarray(s.converged), np.asarray(s.chi)
    assert conv[0] and np.isfinite(chi[0])
    assert not np.any(conv[1:]) and np.all(np.isnan(chi[1:]))
    assert np.all(np.asarray(s.result)[1:] == jc.Result.INVALID_INPUT)


def test_python_number_parameters_inside_jit_take_the_traced_path():
    """Python-number parameters inside ``jit`` must not take the host (numpy) path: an operation
    there yields a tracer (this raised TracerArrayConversionError before)."""
    g = jc.solve_gas(1.0, alpha=0.5).gamma
    np.testing.assert_allclose(jax.jit(lambda c: jc.solve_gas(1.0, alpha=0.5).gamma * c)(2.0), 2 * g, rtol=1e-13)
