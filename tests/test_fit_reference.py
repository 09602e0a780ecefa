"""The fit after the speed-up of issue 17 returns what it returned before (tests/fit_reference.json,
written by tests/fit_reference.py with jaxcouette/fit.py at commit 302ed92), and what it compiles.

* With the old optimiser path (``adam_steps=20``, the old default) the new program — warm-started
  root solves, power-of-two buckets, the intervals in one vmapped program — gives the same
  estimates to 1e-8, standard errors to 1e-6 relative, χ² to 1e-8 relative and interval ends to
  1e-6 (measured: ~1e-15; the roots are the same to root tolerance).
* With the new default (``adam_steps=0``: Levenberg–Marquardt from the start) the fit stops at a
  different point inside the old convergence tolerance (``ftol=1e-10`` on the predicted decrease
  allowed the old fit to stop ~4e-8 in α short of the optimum: with ``ftol=0`` the old path lands
  on the new point): estimates agree to 2e-5 standard errors, interval ends to 1e-6.
* Traces and compilations (``jax.monitoring``, :class:`jaxcouette.programs.ProgramCounter`) and program
  dispatches (calls of the fitting and interval programs) are counted, not timed.

The gas cases share the gas programs of tests/test_fit.py (6 points in the 8-point bucket, one
dataset: the fitting program and the 2-row interval program); imp_joint_profile the impurity
fitting program of tests/test_fit.py; the impurity cases with intervals and the batch case compile
programs of their own and are in the slow suite.
"""
import json
import pathlib

import jax
import numpy as np
import pytest

from jaxcouette.fit import FitData, api, fit_restitution, fit_restitution_batch

REF = json.loads((pathlib.Path(__file__).with_name("fit_reference.json")).read_text())["cases"]
SLOW = {"imp_chi_alpha12", "imp_joint_effective", "gas_batch4"}


def case(name):
    c = REF[name]
    kw = dict(c["kwargs"])
    if "params" in kw:
        kw["params"] = tuple(kw["params"])
    data = FitData(**{k: (np.asarray(v) if isinstance(v, list) else v) for k, v in c["data"].items()})
    return data, kw, c["batched"], c["result"]


def cases():
    return [pytest.param(n, marks=pytest.mark.slow) if n in SLOW else n for n in REF]


def fit(data, kw, batched, **extra):
    return (fit_restitution_batch if batched else fit_restitution)(data, **kw, **extra)


def compare(r, ref, est_atol, se_rtol=1e-6, loss_rtol=1e-8):
    for k, v in ref["params"].items():
        np.testing.assert_allclose(r.params[k], v, rtol=0, atol=est_atol(k), err_msg=k)
        np.testing.assert_allclose(r.stderr[k], ref["stderr"][k], rtol=se_rtol, err_msg=k)
    np.testing.assert_allclose(r.loss, ref["loss"], rtol=loss_rtol, atol=1e-9)
    assert np.all(r.converged) and np.all(np.asarray(ref["converged"]))
    assert list(r.notes) == ref["notes"]
    if ref["intervals"] is None:
        assert r.intervals is None
    else:
        for k, (lo, hi) in ref["intervals"].items():
            np.testing.assert_allclose(r.intervals[k][0], lo, rtol=0, atol=1e-6, err_msg=k)
            np.testing.assert_allclose(r.intervals[k][1], hi, rtol=0, atol=1e-6, err_msg=k)


@pytest.mark.parametrize("name", cases())
def test_same_as_before_on_the_old_path(name):
    data, kw, batched, ref = case(name)
    r = fit(data, kw, batched, adam_steps=20)
    compare(r, ref, lambda k: 1e-8)
    np.testing.assert_allclose(r.shear_rates, ref["shear_rates"], rtol=1e-9)
    np.testing.assert_allclose(r.pulls, ref["pulls"], rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("name", cases())
def test_same_as_before_by_default(name):
    data, kw, batched, ref = case(name)
    r = fit(data, kw, batched)
    # chi2 to 1e-7: on another optimiser path the gamma < 0 reweighting passes (a fixed point
    # stopped at a 1e-3 change of the model error) end at model errors that differ by ~1e-8, which
    # moves chi2 by ~1e-8 at the same estimate (gas_negative_branch: 1.1e-8; the estimate to 1e-11)
    compare(r, ref, lambda k: 2e-5 * np.min(ref["stderr"][k]), se_rtol=1e-5, loss_rtol=1e-7)
    assert np.all(np.asarray(r.iterations) <= np.asarray(ref["iterations"]))  # LM from the start: fewer evaluations


def test_one_program_serves_every_choice(monkeypatch):
    """After the first fit, other parameter choices, fixed values, starts, methods, the reweighting
    passes, the intervals and the other collision-frequency preset trace and compile nothing: every
    dispatch is the one fitting program (a pass is one dispatch, the intervals one per search round)."""
    from jaxcouette.programs import ProgramCounter

    data, kw, _, _ = case("gas_profile_alpha")
    calls = []
    real = api.call
    monkeypatch.setattr(api, "call", lambda prog, *a: calls.append(prog.__name__) or real(prog, *a))
    fit_restitution(data)  # compiles (or loads) the gas fitting program of the 8-point bucket
    calls.clear()
    neg, kw_neg, _, _ = case("gas_negative_branch")
    with ProgramCounter() as pc:
        r1 = fit_restitution(data, params=("z",))
        r2 = fit_restitution(data, init={"alpha": 0.6}, errors_in_a="effective", intervals=False)
        r3 = fit_restitution(neg, **kw_neg)  # reweighting passes
        r4 = fit_restitution(FitData(a=data.a, gamma=data.gamma, gamma_err=data.gamma_err), intervals=False)
        r5 = fit_restitution(data, model="viscosity")  # a preset is a number of the program
    assert (pc.traces, pc.compiles) == (0, 0), pc
    passes = int(next(n for n in r3.notes if "reweighted" in n).split(" in ")[1].split()[0])
    assert set(calls) == {"fit_program"}, calls
    assert 2 + passes + 1 + 2 <= len(calls) <= 2 * (1 + 12) + passes + 1 + (1 + 12), calls
    assert all(r.converged for r in (r1, r2, r3, r4, r5))
    # "viscosity": z = (5/6)(1 - alpha), "gk": z = (1 - alpha)/2; the same z from the same data
    np.testing.assert_allclose(5 / 6 * (1 - r5.params["alpha"]), r1.params["z"], rtol=1e-6)


def test_buckets_waste_at_most_twice():
    for n in range(1, 300):
        nb = api.fit_bucket(n)
        assert nb >= n and (nb == 8 or nb < 2 * n)
        b = api.batch_bucket(n)
        assert n <= b < 2 * n or b == n == 1


@pytest.mark.slow  # compiles small programs of its own (the fit's solves are tested through the fit above)
def test_warm_started_and_given_roots_are_the_roots():
    """gamma_root / chi_root (the fit's root solves) give the roots of solve_gas / solve_impurity from
    any start (a nearby root, or none), and with the root given the same implicit derivatives."""
    import jax.numpy as jnp

    import jaxcouette as jc
    from jaxcouette.critical import critical_for
    from jaxcouette.gas import gamma_root
    from jaxcouette.impurity import chi_root
    from jaxcouette.models import FAMILY
    from jaxcouette.quadrature import get_rule

    a = np.array([0.65, 0.8, 1.2, 2.0])  # both branches at alpha = 0.5 (a_th = 0.7655)
    s = jc.solve_impurity(a, alpha=0.5, alpha12=0.8, mass_ratio=2.0)
    g, c = np.asarray(s.gas.gamma), np.asarray(s.chi)
    r = get_rule("default")
    gc, a2c, _ = critical_for(np.full(4, 0.25), r)

    def roots(al, g0, c0, given=False):
        z = jnp.full(4, 1.0) * (1.0 - al) / 2.0
        gam = gamma_root(jnp.asarray(a), z, gc, a2c, g0, rule=r, given=given)
        chi = chi_root(jnp.asarray(a), al, 0.8, 2.0, 1.0, gam, 1.0, c0, laws=FAMILY, rule=r, given=given)
        return gam, chi

    warm = jax.jit(roots)
    for g0, c0 in ((g * 1.01, c * 0.99), (np.full(4, np.nan), np.full(4, np.nan))):
        gw, cw = warm(0.5, g0, c0)
        np.testing.assert_allclose(gw, g, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(cw, c, rtol=1e-13)
    d_ref = jax.jvp(lambda al: jc.solve_impurity(jnp.asarray(a), alpha=al, alpha12=0.8, mass_ratio=2.0,
                                                 errors="nan").chi, (0.5,), (1.0,))[1]
    for given in (False, True):
        d = jax.jvp(lambda al: roots(al, g, c, given)[1], (0.5,), (1.0,))[1]
        np.testing.assert_allclose(d, d_ref, rtol=1e-10)


@pytest.mark.slow  # the likelihood outside the fitting program: a program of its own
def test_likelihood_is_the_fit_objective():
    """fit.likelihood(theta, data): the whitened residuals the fit minimises (any number of
    observables, Cholesky of the per-point covariance); pure in theta (the same under jit)."""
    from jaxcouette import fit as jfit

    data, kw, _, ref = case("gas_profile_alpha")
    r = fit_restitution(data, intervals=False)
    e = jfit.likelihood({"alpha": r.params["alpha"]}, data)
    assert e.shape == (6, 1)
    np.testing.assert_allclose(e, r.residuals, rtol=1e-9, atol=1e-12)
    chi2 = jax.jit(lambda al: jax.numpy.sum(jfit.likelihood({"alpha": al}, data) ** 2))
    np.testing.assert_allclose(chi2(r.params["alpha"]), r.loss, rtol=1e-10)
    # the gradient at the estimate is ~0 on the scale of the curvature (the foot iterations make
    # the optimum a fixpoint of Gauss-Newton, not an exact stationary point of this chi2)
    assert abs(jax.grad(chi2)(r.params["alpha"])) * r.stderr["alpha"] < 1e-3
    # z instead of alpha (gk: z = (1 - alpha)/2): the same residuals
    np.testing.assert_allclose(jfit.likelihood({"z": 0.5 * (1 - r.params["alpha"])}, data), e, rtol=1e-9, atol=1e-12)
    with pytest.raises(ValueError, match="exactly one of 'alpha' and 'z'"):
        jfit.likelihood({"alpha": 0.5, "z": 0.25}, data)
