"""Tests of jaxcouette.fit: likelihood with errors in a, any parameter, honest intervals, DSMC input.

Compile cost dominates, so every test here runs on one of three programs (which parameters are
free, fixed values, bounds, tolerances and the errors-in-a method are data of the program, and
the number of points is padded to 8): the gas fit of one dataset, its profile-interval program
(2 rows) and the impurity fit of one dataset. The concrete domain checks (and the first warm start
of the root solves) share the solvers' own bucketed programs.

Tolerances: the fit's slope dγ/da is a central difference (relative step 1e-4: error ~1e-8); the
references below use concrete finite differences with step 1e-6 (error ~1e-6 relative, from the
1e-12 root tolerance over the step), so comparisons of slopes, pulls and standard errors use
rtol 1e-5. Reference values of γ and χ come from the solvers, validated against the 30-digit
references elsewhere (tests/test_gas.py, tests/test_impurity.py).
"""
import json

import jax
import numpy as np
import pytest
from scipy.stats import binom

import jaxcouette as jc
from jaxcouette import cli
from jaxcouette.fit import PARAMS, FitData, FitResult, fit_restitution, fit_restitution_batch

A = np.linspace(0.8, 2.0, 6)
ALPHA = 0.5
REL_A, REL_G = 0.01, 0.005  # the noise: 1 % in a, 0.5 % in gamma
N_COVERAGE = 40
LEVEL = 0.6827


def gamma_of(a, alpha=ALPHA):
    return np.asarray(jc.solve_gas(np.asarray(a, float), alpha=alpha).gamma)


def slope_fd(a, alpha=ALPHA, h=1e-6):
    """dγ/da by a concrete central difference (error ~1e-6 relative, see module docstring)."""
    return (gamma_of(a + h, alpha) - gamma_of(a - h, alpha)) / (2 * h)


def coverage_bounds(n, p=LEVEL, tail=0.005):
    """Two-sided 99 % acceptance region of the number of covering intervals: a correct ±1σ
    interval fails this check with probability <= 1 %."""
    return int(binom.ppf(tail, n, p)), int(binom.isf(tail, n, p))


def synthetic(n_sets, seed, a_true=A, alpha=ALPHA):
    """Measured (a, γ) with 1 % Gaussian noise in a and 0.5 % in γ (errors known)."""
    g = gamma_of(a_true, alpha)
    rng = np.random.default_rng(seed)
    a_obs = a_true * (1 + REL_A * rng.standard_normal((n_sets, a_true.size)))
    g_obs = g * (1 + REL_G * rng.standard_normal((n_sets, a_true.size)))
    full = lambda v: np.broadcast_to(v, (n_sets, a_true.size)).copy()  # noqa: E731
    return FitData(a=a_obs, gamma=g_obs, gamma_err=full(REL_G * g), a_err=full(REL_A * a_true))


def eiv_chi2(alphas, a_obs, g_obs, sa, sg, iters=40):
    """Exact errors-in-variables χ² at each α of ``alphas``: Σ_i min_ξ [(a_i − ξ)²/σ_a² +
    (γ_i − γ(ξ; α))²/σ_γ²], each min by a golden-section search on [a_i − 6σ_a, a_i + 6σ_a]
    (bracket / 2e8 after 40 steps: ξ to ~5e-10, the quadratic Q to ~1e-16). Returns (χ², ξ)."""
    al = np.asarray(alphas, float).reshape(-1, 1)
    q = lambda x: ((a_obs - x) / sa) ** 2 + ((g_obs - gamma_of(x, al)) / sg) ** 2  # noqa: E731
    lo, hi = a_obs - 6 * sa + 0 * al, a_obs + 6 * sa + 0 * al
    r = (np.sqrt(5) - 1) / 2
    x1, x2 = hi - r * (hi - lo), lo + r * (hi - lo)
    f1, f2 = q(x1), q(x2)
    for _ in range(iters):
        left = f1 < f2  # golden section: keep [lo, x2] or [x1, hi]; one new evaluation
        lo, hi = np.where(left, lo, x1), np.where(left, x2, hi)
        x1, x2, f1, f2 = (np.where(left, hi - r * (hi - lo), x2), np.where(left, x1, lo + r * (hi - lo)),
                          None, np.where(left, f1, f2))
        new = q(np.where(left, x1, x2))
        f1, f2 = np.where(left, new, f2), np.where(left, f2, new)
    xi = 0.5 * (lo + hi)
    return np.sum(q(xi), axis=-1), xi


# ----------------------------------------------------------------------------- coverage (fast)
def fit_each(data, **kw):
    """Fit every dataset of a batch with the one-dataset program (already compiled for the other
    tests: no batch program to compile in the default suite; the vmapped batch is tested in
    tests/test_fit_coverage.py). Returns (estimates, stderr, (lo, hi), chi2, converged)."""
    rs = [fit_restitution(FitData(a=data.a[i], gamma=data.gamma[i], gamma_err=data.gamma_err[i],
                                  a_err=None if data.a_err is None else data.a_err[i]), **kw)
          for i in range(data.a.shape[0])]
    col = lambda f: np.array([f(r) for r in rs])  # noqa: E731
    return (col(lambda r: r.params["alpha"]), col(lambda r: r.stderr["alpha"]),
            (col(lambda r: r.intervals["alpha"][0]), col(lambda r: r.intervals["alpha"][1])),
            col(lambda r: r.loss), col(lambda r: r.converged), rs[0])


@pytest.fixture(scope="module")
def coverage_runs():
    """40 synthetic datasets fitted with the errors in a, and the same numbers with a taken as
    exact (the likelihood of jaxcouette <= 0.2, issue 14). LM only (adam_steps=0: the optimum,
    not the path, is under test; 5 evaluations per fit instead of 25)."""
    data = synthetic(N_COVERAGE, seed=2024)
    honest = fit_each(data, adam_steps=0)
    naive = fit_each(FitData(a=data.a, gamma=data.gamma, gamma_err=data.gamma_err), adam_steps=0)
    return data, honest, naive


@pytest.mark.slow  # 40 fits (47 s); the 1000-set study: benchmarks/fit_coverage.py
def test_coverage_with_errors_in_a(coverage_runs):
    _, (est, se, (lo, hi), chi2, conv, first), _ = coverage_runs
    assert np.all(conv) and first.errors_in_a == "profile" and first.dof == 5
    k_lo, k_hi = coverage_bounds(N_COVERAGE)
    fisher = int(np.sum(np.abs(est - ALPHA) <= se))
    profile = int(np.sum((lo <= ALPHA) & (ALPHA <= hi)))
    assert k_lo <= fisher <= k_hi, (fisher, k_lo, k_hi)
    assert k_lo <= profile <= k_hi, (profile, k_lo, k_hi)
    # standard errors describe the scatter: the sample sd of 40 estimates has a relative error
    # of 1/sqrt(2*39) = 11 %, so a ratio outside [0.7, 1.4] (> 3 of those) is a failure
    ratio = se.mean() / est.std(ddof=1)
    assert 0.7 < ratio < 1.4, ratio
    # chi2 of a correct likelihood: mean = dof = 5 with sd sqrt(2*5/40) = 0.5 for the mean
    assert abs(chi2.mean() - 5) < 2.0, chi2.mean()
    # the interval brackets the estimate and has the Fisher width to O(noise) (nearly quadratic)
    assert np.all((lo < est) & (est < hi))
    np.testing.assert_allclose(0.5 * (hi - lo), se, rtol=0.05)


@pytest.mark.slow  # 40 fits (47 s); the 1000-set study: benchmarks/fit_coverage.py
def test_ignoring_errors_in_a_undercovers(coverage_runs):
    """The failure of issue 14, on the same data: the a-exact likelihood covers far too rarely."""
    _, honest, (est, se, _, chi2, conv, first) = coverage_runs
    k_lo, _ = coverage_bounds(N_COVERAGE)
    assert first.errors_in_a == "none" and np.all(conv)
    assert int(np.sum(np.abs(est - ALPHA) <= se)) < k_lo
    assert se.mean() < 0.2 * est.std(ddof=1)
    assert chi2.mean() > 10 * first.dof  # and the chi2 says so
    # the errors in a widen the standard error by more than an order of magnitude here
    assert np.all(honest[1] > 10 * se)


# ----------------------------------------------------------------------------- the likelihood
@pytest.fixture(scope="module")
def one_set():
    d = synthetic(1, seed=7)
    return FitData(a=d.a[0], gamma=d.gamma[0], gamma_err=d.gamma_err[0], a_err=d.a_err[0])


def test_noiseless_recovery_and_fisher_error():
    g = gamma_of(A)
    sg, sa = np.full(6, 0.002), 0.01 * A
    r = fit_restitution(FitData(a=A, gamma=g, gamma_err=sg), intervals=False)
    assert isinstance(r, FitResult) and r.converged and r.names == ("alpha",) and r.covariance.shape == (1, 1)
    assert abs(r.params["alpha"] - ALPHA) < 1e-6 and r.loss < 1e-8 and r.errors_in_a == "none"
    h = 1e-6
    dg = (gamma_of(A, ALPHA + h) - gamma_of(A, ALPHA - h)) / (2 * h)
    np.testing.assert_allclose(r.stderr["alpha"], 1 / np.sqrt(np.sum((dg / sg) ** 2)), rtol=1e-5)
    # with errors in a the Fisher error uses the effective variance σ_γ² + (dγ/da)² σ_a²
    ra = fit_restitution(FitData(a=A, gamma=g, gamma_err=sg, a_err=sa), intervals=False)
    v = slope_fd(A)
    want = 1 / np.sqrt(np.sum(dg**2 / (sg**2 + v**2 * sa**2)))
    np.testing.assert_allclose(ra.stderr["alpha"], want, rtol=1e-5)
    np.testing.assert_allclose(ra.shear_rates, A, atol=1e-9)  # noiseless: the foot is the measured a


def test_effective_variance_with_covariance(one_set):
    """errors_in_a="effective": pulls = (γ − γ(a))/√(σ_γ² + v²σ_a² − 2 v cov(a, γ)), v = dγ/da."""
    d = one_set
    cov = 0.3 * d.a_err * d.gamma_err * np.sign(np.arange(6) - 2.5)  # correlation ±0.3
    dd = FitData(a=d.a, gamma=d.gamma, gamma_err=d.gamma_err, a_err=d.a_err, cov_a_gamma=cov)
    r = fit_restitution(dd, errors_in_a="effective", intervals=False)
    assert r.converged and r.errors_in_a == "effective" and not any("cov_a_gamma" in n for n in r.notes)
    al = r.params["alpha"]
    v = slope_fd(d.a, al)
    s2 = d.gamma_err**2 + v**2 * d.a_err**2 - 2 * v * cov
    pulls = (d.gamma - gamma_of(d.a, al)) / np.sqrt(s2)
    np.testing.assert_allclose(r.pulls[:, 0], pulls, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(r.loss, np.sum(pulls**2), rtol=1e-5)
    np.testing.assert_allclose(r.shear_rates, d.a)
    # without the covariance the note says it was taken as 0
    r0 = fit_restitution(d, errors_in_a="effective", intervals=False)
    assert "no cov_a_gamma given: taken as 0" in r0.notes


def test_profile_likelihood_is_the_exact_errors_in_variables_chi2(one_set):
    """χ² of errors_in_a="profile" equals the brute-force minimum over the true shear rates, and
    the profile-likelihood interval ends sit at Δχ² = 1 of that exact χ²."""
    d = one_set
    r = fit_restitution(d)
    assert r.converged and r.intervals is not None and r.level == LEVEL
    al = r.params["alpha"]
    h = 0.2 * r.stderr["alpha"]
    lo, hi = r.intervals["alpha"]
    # one α per call: six points use the solver's 8-point program (compiled by the other tests)
    (exact, xi), *rest = [eiv_chi2(x, d.a, d.gamma, d.a_err, d.gamma_err) for x in (al, al - h, al + h, lo, hi)]
    cm, cp, clo, chi_ = (float(c[0]) for c, _ in rest)
    exact = float(exact[0])
    # two Gauss–Newton foot steps converge quadratically: differences at the solver's rounding
    np.testing.assert_allclose(r.loss, exact, rtol=1e-7)
    np.testing.assert_allclose(r.shear_rates, xi[0], rtol=1e-7)
    # the fitted value minimises the exact χ² (Δχ² at ±0.2 σ is 0.04; first difference ~ 0)
    assert abs(cp - cm) < 1e-3 and 0.03 < 0.5 * (cp + cm) - exact < 0.05
    # the search stops at |√Δχ² − 1| <= 1e-3, i.e. |Δχ² − 1| <= 2e-3
    assert abs(clo - exact - 1.0) < 2.5e-3 and abs(chi_ - exact - 1.0) < 2.5e-3
    # the effective variance is the same likelihood to first order in σ_a: estimates agree to a
    # small fraction of a standard error
    re = fit_restitution(d, errors_in_a="effective", intervals=False)
    assert abs(re.params["alpha"] - al) < 0.05 * r.stderr["alpha"]
    assert r.dof == 5 and 0 < r.p_value < 1
    np.testing.assert_allclose(np.sum(r.residuals**2), r.loss, rtol=1e-10)


def test_batch_api_on_one_dataset(one_set):
    """fit_restitution_batch returns leading batch axes (B = 1 shares the one-dataset program;
    larger vmapped batches are tested in tests/test_fit_coverage.py)."""
    rb = fit_restitution_batch([one_set], intervals=False)
    r1 = fit_restitution(one_set, intervals=False)
    assert rb.params["alpha"].shape == (1,) and rb.pulls.shape == (1, 6, 1) and rb.covariance.shape == (1, 1, 1)
    assert rb.params["alpha"][0] == r1.params["alpha"] and rb.loss[0] == r1.loss
    with pytest.raises(ValueError, match=r"data\.a must be \(batch, n\)"):
        fit_restitution_batch(one_set)


def test_z_is_what_gas_data_determine(one_set):
    d = one_set
    ra = fit_restitution(d)
    rz = fit_restitution(d, params=("z",))
    assert rz.converged and rz.names == ("z",)
    # gk: z = (1 − α)/2 — the same likelihood, so the same χ², and z's error is half α's
    np.testing.assert_allclose(rz.params["z"], 0.5 * (1 - ra.params["alpha"]), rtol=1e-7)
    np.testing.assert_allclose(rz.loss, ra.loss, rtol=1e-8)
    np.testing.assert_allclose(rz.stderr["z"], 0.5 * ra.stderr["alpha"], rtol=1e-6)
    lo, hi = rz.intervals["z"]
    # interval ends are located to |√Δχ² − 1| <= 1e-3, i.e. to ~1e-3 standard errors
    np.testing.assert_allclose([lo, hi], 0.5 * (1 - np.array(ra.intervals["alpha"][::-1])),
                               atol=2e-3 * rz.stderr["z"])
    assert rz.values["alpha"] is None and ra.values["z"] == pytest.approx(rz.params["z"], rel=1e-7)
    with pytest.raises(ValueError, match="alpha and z cannot both be fitted"):
        fit_restitution(d, params=("alpha", "z"))
    with pytest.raises(ValueError, match="alpha and z both given"):
        fit_restitution(d, params=("z",), alpha=0.5)


def test_interval_stops_at_the_parameter_bound():
    """Nearly elastic gas and large errors: the likelihood does not rise by 1 before α = 1."""
    a = np.linspace(0.5, 1.5, 6)
    g = gamma_of(a, 0.97)
    # σ = 0.06: from α = 0.97 to 1 the six γ move by 0.009–0.024, Δχ² ≈ 0.5 < 1
    r = fit_restitution(FitData(a=a, gamma=g, gamma_err=np.full(6, 0.06)), init={"alpha": 0.9})
    lo, hi = r.intervals["alpha"]
    assert hi == 1.0 and lo < r.params["alpha"] < hi
    assert any("bound on the upper side" in n for n in r.notes)


# ----------------------------------------------------------------------------- gamma < 0 points
A_NEG = np.array([0.65, 0.70, 0.90, 1.2, 1.6, 2.0])  # a_c = 0.6097, a_th = 0.7655 at α = 0.5 (gk)


def test_gamma_negative_points_are_down_weighted_by_their_ambiguity():
    g = gamma_of(A_NEG)
    rng = np.random.default_rng(11)
    sg = np.full(6, 0.001)
    d = FitData(a=A_NEG, gamma=g + sg * rng.standard_normal(6), gamma_err=sg)
    r = fit_restitution(d, intervals=False)
    assert r.converged and np.all(r.ambiguity[:2] > 0) and np.all(r.ambiguity[2:] == 0)
    assert any("reweighted" in n for n in r.notes)
    sol = jc.solve_gas(A_NEG, alpha=r.params["alpha"])
    amb, gm = np.asarray(sol.ambiguity), np.asarray(sol.gamma)
    np.testing.assert_allclose(r.ambiguity, amb, rtol=1e-8)
    # documented rule: model error ambiguity·|γ| added in quadrature (reweighted until its sd
    # moves by < 1e-3 of σ_γ, so the pulls agree to ~1e-3 relative)
    np.testing.assert_allclose(r.pulls[:, 0], (d.gamma - gm) / np.sqrt(sg**2 + (amb * gm) ** 2), rtol=2e-3, atol=1e-6)
    ri = fit_restitution(d, ambiguity="ignore", intervals=False)
    np.testing.assert_allclose(ri.pulls[:, 0], (d.gamma - gamma_of(A_NEG, ri.params["alpha"])) / sg, rtol=1e-6,
                               atol=1e-8)
    # a point just above a_c, where the continuation is O(1) ambiguous, is refused by name
    ac = float(sol.a_c[0])
    a2 = A_NEG.copy()
    a2[0] = ac * 1.002
    d2 = FitData(a=a2, gamma=gamma_of(a2), gamma_err=sg)
    with pytest.raises(ValueError, match=r"data\.a: 1 point\(s\) lie where the gamma < 0 continuation .*ambiguity"):
        fit_restitution(d2, init={"alpha": 0.5}, intervals=False)
    kept = fit_restitution(d2, init={"alpha": 0.5}, intervals=False, max_ambiguity=None)
    assert kept.ambiguity[0] > 0.25 and abs(kept.pulls[0, 0]) < 1e-3


# ----------------------------------------------------------------------------- impurity
A_IMP = np.linspace(0.9, 1.8, 5)


@pytest.fixture(scope="module")
def impurity_truth():
    s = jc.solve_impurity(A_IMP, alpha=0.6, alpha12=0.8, mass_ratio=2.0)
    return np.asarray(s.gas.gamma), np.asarray(s.chi)


@pytest.mark.slow  # 37 s; impurity fits stay in the default tier via tests/test_fit_reference.py
def test_impurity_chi_recovers_alpha12(impurity_truth):
    _, chi = impurity_truth
    err = np.full(5, 0.005)
    r = fit_restitution(FitData(a=A_IMP, chi=chi, chi_err=err, mass_ratio=2.0), params=("alpha12",), alpha=0.6,
                        init={"alpha12": 0.5}, intervals=False)
    assert r.converged and r.observables == ("chi",) and r.dof == 4
    assert abs(r.params["alpha12"] - 0.8) < 1e-6 and r.stderr["alpha12"] > 0
    assert r.values == pytest.approx({"alpha": 0.6, "z": 0.2, "alpha12": r.params["alpha12"], "mass_ratio": 2.0,
                                      "size_ratio": 1.0})


@pytest.mark.parametrize("name, true", [("mass_ratio", 2.0), ("size_ratio", 1.5)])
def test_impurity_ratios_can_be_fitted(name, true):
    """μ or ω from noiseless γ + χ data (the other impurity parameters known)."""
    s = jc.solve_impurity(A_IMP, alpha=0.6, mass_ratio=2.0, size_ratio=1.5)
    known = {"mass_ratio": 2.0, "size_ratio": 1.5}
    known.pop(name)
    d = FitData(a=A_IMP, gamma=np.asarray(s.gas.gamma), gamma_err=np.full(5, 0.002), chi=np.asarray(s.chi),
                chi_err=np.full(5, 0.005), **known)
    r = fit_restitution(d, params=(name,), alpha=0.6, init={name: 1.0}, intervals=False)
    assert r.converged and abs(r.params[name] - true) < 1e-6 * true and r.values[name] == r.params[name]


def test_joint_gamma_chi_with_errors_in_a(impurity_truth):
    """γ and χ at the same noisy a: the joint covariance S (correlated through the common a error)."""
    g, chi = impurity_truth
    rng = np.random.default_rng(3)
    sa, sg, sc = 0.01 * A_IMP, 0.005 * g, np.full(5, 0.005)
    d = FitData(a=A_IMP * (1 + 0.01 * rng.standard_normal(5)), a_err=sa, gamma=g * (1 + 0.005 * rng.standard_normal(5)),
                gamma_err=sg, chi=chi + sc * rng.standard_normal(5), chi_err=sc, mass_ratio=2.0,
                cov_gamma_chi=0.2 * sg * sc)
    # intervals=False: the impurity interval program (4 rows) is compiled only in the slow suite
    # (tests/test_fit_reference.py, imp_joint_effective: these data, intervals against jaxcouette 0.2)
    r = fit_restitution(d, params=("alpha", "alpha12"), errors_in_a="effective", intervals=False)
    assert r.converged and r.observables == ("gamma", "chi") and r.dof == 8
    for k, true in (("alpha", 0.6), ("alpha12", 0.8)):
        assert abs(r.params[k] - true) < 3 * r.stderr[k]
    # the whitened residuals of (γ, χ) at one a: S = C + σ_a² v vᵀ (v = (dγ/da, dχ/da) at the
    # measured a for the effective variance); check point 0 against a direct computation
    h = 1e-6
    sol = lambda x: jc.solve_impurity(x, alpha=r.params["alpha"], alpha12=r.params["alpha12"], mass_ratio=2.0)  # noqa: E731
    y = lambda x: np.array([float(sol(x).gas.gamma), float(sol(x).chi)])  # noqa: E731
    a0 = float(d.a[0])
    v = (y(a0 + h) - y(a0 - h)) / (2 * h)
    S = np.array([[sg[0] ** 2, 0.2 * sg[0] * sc[0]], [0.2 * sg[0] * sc[0], sc[0] ** 2]]) + sa[0] ** 2 * np.outer(v, v)
    rt = np.array([d.gamma[0], d.chi[0]]) - y(a0)
    np.testing.assert_allclose(np.sum(r.residuals[0] ** 2), rt @ np.linalg.solve(S, rt), rtol=1e-5)
    np.testing.assert_allclose(r.pulls[0], rt / np.sqrt(np.diag(S)), rtol=1e-5)
    # z instead of alpha (preset gk: alpha = 1 − 2z): the same fit
    rz = fit_restitution(d, params=("z", "alpha12"), errors_in_a="effective", intervals=False)
    np.testing.assert_allclose(rz.params["z"], 0.5 * (1 - r.params["alpha"]), rtol=1e-6)
    np.testing.assert_allclose(rz.loss, r.loss, rtol=1e-7)


# ----------------------------------------------------------------------------- from_measurements
class Measurement:
    """A stand-in for the coming DSMC Measurement pytree: attribute access only (no keys)."""

    def __init__(self, **fields):
        self.__dict__.update(fields)


def test_from_measurements_dicts_today():
    runs = [dict(a=1.0 + 0.1 * i, a_err=0.01, gamma=0.1 + 0.05 * i, gamma_err=0.002, chi=1.5 + 0.02 * i,
                 chi_err=0.01, eta=0.5, eta_err=0.01, wall_time=3.0) for i in range(3)]
    d = FitData.from_measurements(runs, mass_ratio=2.0)
    np.testing.assert_allclose(d.a, [1.0, 1.1, 1.2])
    np.testing.assert_allclose(d.cov_a_gamma, 0.0)
    assert d.mass_ratio == 2.0 and d.size_ratio is None
    assert set(d.notes) == {"no cov_a_gamma in the measurements: taken as 0", "no cov_a_chi in the measurements: taken as 0",
                            "no cov_gamma_chi in the measurements: taken as 0"}
    g = FitData.from_measurements(runs, observables=("gamma",))
    assert g.chi is None and g.cov_a_chi is None and g.notes == ("no cov_a_gamma in the measurements: taken as 0",)


def test_from_measurements_ensemble_and_tracer_axes():
    E, K = 3, 2
    a = np.array([0.9, 1.1, 1.3])
    chi = np.array([[1.5, 0.8], [1.55, 0.82], [1.6, 0.84]])  # (E, K): mass ratios 2 and 0.5
    m = Measurement(a=a, a_err=np.full(E, 0.01), gamma=np.array([0.02, 0.08, 0.15]), gamma_err=np.full(E, 0.002),
                    chi=chi, chi_err=np.full((E, K), 0.01), cov_a_gamma=np.full(E, 1e-6),
                    cov_a_chi=np.full((E, K), 2e-6), cov_gamma_chi=np.array([[1e-7, 2e-7]] * E),
                    settings=dict(alpha=0.5, model="gk", mass_ratio=np.array([2.0, 0.5]), size_ratio=1.0))
    d = FitData.from_measurements(m, tracer=1)
    np.testing.assert_allclose(d.chi, chi[:, 1])
    np.testing.assert_allclose(d.cov_a_chi, 2e-6)
    np.testing.assert_allclose(d.cov_gamma_chi, 2e-7)
    assert d.mass_ratio == 0.5 and d.size_ratio == 1.0 and d.notes == ()
    d2 = FitData.from_measurements([m, m], tracer=2.0)  # by mass ratio; E axes concatenated
    assert d2.a.shape == (6,) and d2.mass_ratio == 2.0
    np.testing.assert_allclose(d2.chi, np.tile(chi[:, 0], 2))
    with pytest.raises(ValueError, match="2 tracers"):
        FitData.from_measurements(m)
    with pytest.raises(ValueError, match=r"tracer=3\.0: results\[0\] has mass ratios \[2\.0, 0\.5\]"):
        FitData.from_measurements(m, tracer=3.0)
    other = Measurement(**{**vars(m), "settings": {**m.settings, "alpha": 0.7}})
    with pytest.raises(ValueError, match=r"results\[1\] has alpha = 0\.7 but results\[0\] has 0\.5"):
        FitData.from_measurements([m, other], tracer=0)
    # a covariance matrix over (a, gamma, chi) instead of the pairwise fields
    C = np.zeros((E, K, 3, 3)) + np.array([[1e-4, 3e-6, 4e-6], [3e-6, 4e-6, 5e-7], [4e-6, 5e-7, 1e-4]])
    mm = Measurement(**{k: v for k, v in vars(m).items() if not k.startswith("cov_")}, covariance=C)
    d3 = FitData.from_measurements(mm, tracer=0)
    np.testing.assert_allclose([d3.cov_a_gamma[0], d3.cov_a_chi[0], d3.cov_gamma_chi[0]], [3e-6, 4e-6, 5e-7])


def test_from_measurements_then_fit(impurity_truth):
    """End to end on the impurity program: a list of per-run measurements with block covariances."""
    g, chi = impurity_truth
    rng = np.random.default_rng(5)
    runs = []
    for i, a in enumerate(A_IMP):
        sa, sg, sc = 0.01 * a, 0.005 * g[i], 0.005
        runs.append(dict(a=a + sa * rng.standard_normal(), a_err=sa, gamma=g[i] + sg * rng.standard_normal(),
                         gamma_err=sg, chi=chi[i] + sc * rng.standard_normal(), chi_err=sc,
                         cov_a_gamma=0.1 * sa * sg, cov_a_chi=-0.1 * sa * sc, cov_gamma_chi=0.0,
                         mass_ratio=2.0, alpha=0.6, alpha12=0.8, model="gk"))
    d = FitData.from_measurements(runs)
    assert d.notes == () and d.mass_ratio == 2.0
    r = fit_restitution(d, params=("alpha12",), alpha=0.6, intervals=False)
    assert r.converged and abs(r.params["alpha12"] - 0.8) < 3 * r.stderr["alpha12"] and r.dof == 9
    assert np.all(np.isfinite(r.pulls)) and r.pulls.shape == (5, 2)


def test_the_data_system_decides_the_model_and_the_fixed_values(impurity_truth):
    """FitData.system (e.g. of DSMC runs): the fit takes the model and every value it does not fit
    from it, with no keyword; a keyword that contradicts it raises naming both values."""
    g, chi = impurity_truth  # theory at alpha = 0.6, alpha12 = 0.8, mu = 2, gk (impurity_truth)
    sysm = jc.System.of(alpha=0.6, alpha12=0.8, mass_ratio=2.0, model="gk")
    base = dict(a=A_IMP, gamma=g, gamma_err=0.005 * np.abs(g), chi=chi, chi_err=np.full(len(A_IMP), 0.005))
    with_system = FitData(**base, system=sysm)  # no mass_ratio field: the system's tracer gives it
    r = fit_restitution(with_system, params=("alpha12",), intervals=False)
    ref = fit_restitution(FitData(**base, mass_ratio=2.0), params=("alpha12",), alpha=0.6, model="gk",
                          intervals=False)
    assert r.params == ref.params and r.loss == ref.loss and r.model == "gk"
    assert r.system == jc.System.of(alpha=0.6, alpha12=r.params["alpha12"], mass_ratio=2.0)
    # system= for data without one: the same
    assert fit_restitution(FitData(**base), system=sysm, params=("alpha12",), intervals=False).params == r.params
    with pytest.raises(ValueError, match=r"model='viscosity' contradicts the data's system \(model = 'gk'\)"):
        fit_restitution(with_system, params=("alpha12",), model="viscosity", intervals=False)
    with pytest.raises(ValueError, match=r"alpha=0.5 contradicts the data's system \(alpha = 0.6\)"):
        fit_restitution(with_system, params=("alpha12",), alpha=0.5, intervals=False)
    with pytest.raises(ValueError, match=r"data.mass_ratio=3.0 contradicts the data's system \(mass_ratio = 2.0\)"):
        fit_restitution(FitData(**base, mass_ratio=3.0, system=sysm), params=("alpha12",), intervals=False)
    with pytest.raises(ValueError, match=r"system= contradicts the data's system \(alpha \(0.5 vs 0.6\)"):
        fit_restitution(with_system, system=jc.System.of(alpha=0.5, mass_ratio=2.0), params=("alpha12",))
    with pytest.raises(ValueError, match="system must be a jaxcouette.System"):
        FitData(**base, system="gk")


@pytest.mark.slow  # two DSMC runs (~1 min on 2 cores)
def test_a_viscosity_dsmc_run_is_fitted_with_its_own_preset():
    """Issue 24: DSMC runs with model="viscosity" -> FitData.from_measurements -> fit_restitution with
    no keyword fits the viscosity preset (it used to fit "gk" without a word: alpha 0.511, chi2 154/3);
    the run's system is carried, a contradicting model raises."""
    from jaxcouette import dsmc

    m = dsmc.run_couette(alpha=0.6, model="viscosity", wall_speed=[14.0, 20.0], length=8.0, particles=4000,
                         steps=3000, mass_ratio=2.0, key=1)
    data = FitData.from_measurements(m)
    assert data.system == m.system and data.system.model == "viscosity"
    r = fit_restitution(data, params=("alpha",), intervals=False)
    assert r.model == "viscosity" and r.converged
    assert abs(r.params["alpha"] - 0.6) < 4 * r.stderr["alpha"], (r.params, r.stderr)
    assert r.p_value > 1e-3, r.loss
    with pytest.raises(ValueError, match=r"model='gk' contradicts the data's system \(model = 'viscosity'\)"):
        fit_restitution(data, params=("alpha",), model="gk")


# ----------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("kw, text", [
    (dict(gamma=np.ones(5)), r"data\.gamma has 5 values but data\.a has 6"),
    (dict(a_err=np.full(4, 0.01)), r"data\.a_err has 4 values but data\.a has 6"),
    (dict(gamma_err=np.zeros(6)), r"data\.gamma_err must lie in \(0, inf\), got 0\.0 \(at index 0\)"),
    (dict(a_err=-np.ones(6)), r"data\.a_err must lie in \(0, inf\), got -1\.0"),
    (dict(gamma=np.array([0.1, 0.2, np.nan, 0.3, 0.4, 0.5])), r"data\.gamma must be finite, got nan \(at index 2\)"),
    (dict(a=-A), r"data\.a must lie in \[0, inf\)"),
    (dict(cov_a_gamma=np.full(6, 1.0)), r"data\.cov_a_gamma: the covariance .* not positive definite"),
    (dict(gamma_err=None), r"data\.a_err needs the errors of the values too"),
    (dict(chi_err=np.full(6, 0.01)), r"data\.chi_err is given without data\.chi"),
])
def test_bad_data_raise_naming_the_field(kw, text):
    base = dict(a=A, gamma=gamma_of(A), gamma_err=np.full(6, 0.002), a_err=np.full(6, 0.01))
    base.update(kw)
    with pytest.raises(ValueError, match=text):
        fit_restitution(FitData(**base))


@pytest.mark.parametrize("kw, text", [
    (dict(params=("beta",)), "params must be distinct names from"),
    (dict(params=("alpha", "alpha")), "params must be distinct names from"),
    (dict(params=("alpha",), alpha=0.5), r"alpha is both fitted .* and fixed \(alpha=0\.5\)"),
    (dict(params=("alpha", "alpha12")), r"alpha12 can only be fitted from impurity \(chi\) data"),
    (dict(params=("alpha",), init={"alpha12": 0.5}), "init has entries for parameters that are not fitted"),
    (dict(params=("alpha",), init={"alpha": 1.5}), r"init\['alpha'\] must lie in \(0, 1\)"),
    (dict(params=("alpha",), errors_in_a="exact"), "errors_in_a must be one of"),
    (dict(params=("alpha",), level=1.5), r"level must lie in \(0, 1\)"),
])
def test_bad_arguments_raise(kw, text):
    with pytest.raises(ValueError, match=text):
        fit_restitution(FitData(a=A, gamma=gamma_of(A)), **kw)


def test_impurity_arguments_raise():
    d = FitData(a=A, chi=np.full(6, 1.5), chi_err=np.full(6, 0.01), mass_ratio=2.0)
    with pytest.raises(ValueError, match=r"mass_ratio is both fitted .* and fixed \(data\.mass_ratio = 2\.0\)"):
        fit_restitution(d, params=("mass_ratio",), alpha=0.5)
    with pytest.raises(ValueError, match=r"alpha12 is both fitted .* and fixed \(alpha12=0\.7\)"):
        fit_restitution(d, params=("alpha", "alpha12"), alpha12=0.7)
    with pytest.raises(ValueError, match="chi data need data.mass_ratio"):
        fit_restitution(FitData(a=A, chi=np.full(6, 1.5)), params=("alpha",))
    with pytest.raises(ValueError, match="give the errors of every observable"):
        fit_restitution(FitData(a=A, gamma=gamma_of(A), chi=np.full(6, 1.5), chi_err=np.full(6, 0.01), mass_ratio=2.0))


def test_points_below_critical_shear_rate_raise():
    ac = float(jc.solve_gas(1.0, alpha=0.7).a_c)
    a = A.copy()
    a[0] = 0.5 * ac
    with pytest.raises(ValueError, match=r"data\.a: 1 point\(s\) have no Couette solution .*a_c = 0\.394.*BELOW_CRITICAL"):
        fit_restitution(FitData(a=a, gamma=gamma_of(A)), init={"alpha": 0.7})


def test_params_and_pytree():
    assert PARAMS == ("alpha", "alpha12", "mass_ratio", "size_ratio", "z")
    d = FitData(a=A, gamma=gamma_of(A))
    assert len(jax.tree_util.tree_leaves(d)) == 2
    d2 = jax.tree_util.tree_map(lambda x: 2 * x, d)
    assert isinstance(d2, FitData) and d2.chi is None and d2.notes == ()
    np.testing.assert_allclose(d2.a, 2 * A)


# ----------------------------------------------------------------------------- command line
def test_cli_fit_with_a_err_writes_json_and_residual_plot(tmp_path, one_set, capsys):
    d = one_set
    p = tmp_path / "d.csv"
    rows = zip(d.a, d.a_err, d.gamma, d.gamma_err)
    p.write_text("a,a_err,gamma,gamma_err,run\n" + "".join(f"{a!r},{ae!r},{g!r},{ge!r},{i}\n"
                                                           for i, (a, ae, g, ge) in enumerate(
                                                               (float(w), float(x), float(y), float(z))
                                                               for w, x, y, z in rows)))
    out = tmp_path / "est.json"
    assert cli.main(["fit", str(p), "--params", "z", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "(ignored: run)" in text and "chi2 =" in text and "profile 68.3 % interval" in text
    est = json.loads(out.read_text())
    ref = fit_restitution(d, params=("z",))
    res = est["result"]
    assert est["params"] == ["z"] and res["params"]["z"] == pytest.approx(ref.params["z"], rel=1e-9)
    assert res["dof"] == 5 and res["errors_in_a"] == "profile" and len(res["pulls"]) == 6
    png = tmp_path / "est_residuals.png"
    assert png.exists() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
