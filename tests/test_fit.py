"""Tests of jaxcouette.fit: recovery of restitution coefficients from synthetic theory data.

Compile cost dominates (~20 s per fit configuration), so the module compiles three fitting
programs only: the vmapped gas fit (batch of 3: noiseless + 2 noisy datasets) and one single
impurity fit (reused for noiseless and noisy data); all shapes are fixed.
"""
import jax
import numpy as np
import pytest

import jaxcouette as jc
from jaxcouette.fit import FitData, FitResult, fit_restitution, fit_restitution_batch

A = np.linspace(0.8, 2.0, 6)
ALPHA = 0.5
ERR = 0.002


@pytest.fixture(scope="module")
def gamma_true():
    return np.asarray(jc.solve_gas(A, alpha=ALPHA).gamma)


@pytest.fixture(scope="module")
def batch(gamma_true):
    """Three independent datasets (noiseless, two noisy) fitted in one vmap."""
    rng = np.random.default_rng(1)
    gs = [gamma_true, gamma_true + ERR * rng.standard_normal(6), gamma_true + ERR * rng.standard_normal(6)]
    ds = [FitData(a=A, gamma=g, gamma_err=np.full(6, ERR)) for g in gs]
    return ds, fit_restitution_batch(ds, params=("alpha",))


def test_batch_vmap_recovers_alpha(batch):
    ds, res = batch
    assert isinstance(res, FitResult)
    assert res.params["alpha"].shape == (3,)
    assert np.all(res.converged)
    # noiseless: to 1e-6; noisy: within 3 standard errors
    assert abs(res.params["alpha"][0] - ALPHA) < 1e-6
    assert np.all(np.abs(res.params["alpha"][1:] - ALPHA) < 3 * res.stderr["alpha"][1:])
    assert res.loss[0] < 1e-8
    # standard error = sqrt((J^T W J)^-1) at the optimum, checked against a finite-difference J
    h = 1e-6
    gp = np.asarray(jc.solve_gas(A, alpha=ALPHA + h).gamma)
    gm = np.asarray(jc.solve_gas(A, alpha=ALPHA - h).gamma)
    J = (gp - gm) / (2 * h) / ERR
    np.testing.assert_allclose(res.stderr["alpha"][0], 1 / np.sqrt(J @ J), rtol=1e-5)


def test_impurity_chi_recovers_alpha12():
    a = np.linspace(0.9, 1.8, 5)
    sol = jc.solve_impurity(a, alpha=0.6, alpha12=0.8, mass_ratio=2.0)
    chi = np.asarray(sol.chi)
    err = np.full(5, 0.005)
    d = FitData(a=a, chi=chi, chi_err=err, mass_ratio=2.0)
    r = fit_restitution(d, params=("alpha12",), alpha=0.6, init={"alpha12": 0.5})
    assert r.converged and isinstance(r.params["alpha12"], float) and r.iterations > 0
    assert r.model == "gk" and r.names == ("alpha12",) and r.covariance.shape == (1, 1)
    assert abs(r.params["alpha12"] - 0.8) < 1e-6
    assert r.stderr["alpha12"] > 0
    # same compiled program (same shapes and config) on noisy chi: within 3 standard errors
    rng = np.random.default_rng(3)
    rn = fit_restitution(FitData(a=a, chi=chi + err * rng.standard_normal(5), chi_err=err, mass_ratio=2.0),
                         params=("alpha12",), alpha=0.6, init={"alpha12": 0.5})
    assert rn.converged and abs(rn.params["alpha12"] - 0.8) < 3 * rn.stderr["alpha12"]


def test_points_below_critical_shear_rate_raise(gamma_true):
    ac = float(jc.solve_gas(1.0, alpha=0.7).a_c)
    a = A.copy()
    a[0] = 0.5 * ac
    with pytest.raises(ValueError, match="a_c"):
        fit_restitution(FitData(a=a, gamma=gamma_true), init={"alpha": 0.7})


@pytest.mark.parametrize("field", ["a", "gamma", "gamma_err"])
def test_nonfinite_data_raise(gamma_true, field):
    kw = dict(a=A.copy(), gamma=gamma_true.copy(), gamma_err=np.full(6, ERR))
    kw[field][2] = np.nan if field != "gamma_err" else np.inf
    with pytest.raises(ValueError, match="non-finite"):
        fit_restitution(FitData(**kw))


def test_bad_arguments_raise(gamma_true):
    d = FitData(a=A, gamma=gamma_true)
    with pytest.raises(ValueError, match="params"):
        fit_restitution(d, params=("beta",))
    with pytest.raises(ValueError, match="chi"):
        fit_restitution(d, params=("alpha", "alpha12"))
    with pytest.raises(ValueError, match="shape"):
        fit_restitution(FitData(a=A, gamma=gamma_true[:3]))
    with pytest.raises(ValueError, match="mass_ratio"):
        fit_restitution(FitData(a=A, chi=np.ones(6)), params=("alpha",))
    with pytest.raises(ValueError, match="> 0"):
        fit_restitution(FitData(a=A, gamma=gamma_true, gamma_err=np.zeros(6)))


def test_fitdata_is_pytree(gamma_true):
    d = FitData(a=A, gamma=gamma_true)
    leaves = jax.tree_util.tree_leaves(d)
    assert len(leaves) == 2
    d2 = jax.tree_util.tree_map(lambda x: 2 * x, d)
    assert isinstance(d2, FitData) and d2.chi is None
    np.testing.assert_allclose(d2.a, 2 * A)
