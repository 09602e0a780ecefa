"""Tests of the DSMC error analysis (jaxcouette.dsmc.errors) and its use in dsmc.measure.

Default tier: the estimators on synthetic AR(1) series x_t = ρ x_{t−1} + ε_t, whose integrated
autocorrelation time τ_int = (1+ρ)/(2(1−ρ)) and exact variance of the mean

    var(x̄) = σ_x²/N · [(1+ρ)/(1−ρ) − 2ρ(1−ρ^N)/(N(1−ρ)²)],   σ_x² = 1/(1−ρ²),

are known (cheap: numpy only), and the measurement path on synthetic block sums. Slow tier: the
replicate coverage of real DSMC runs (scatter of independent members / reported error).
"""
import dataclasses
import math
import warnings

import jax
import numpy as np
import pytest

from jaxcouette import dsmc
from jaxcouette.dsmc import errors as E


def ar1(rho, n, m, seed, burn=None):
    """m independent stationary AR(1) series of length n (unit innovations), shape (n, m)."""
    rng = np.random.default_rng(seed)
    x = np.empty((n, m))
    x[0] = rng.standard_normal(m) / math.sqrt(1 - rho * rho)  # stationary start
    eps = rng.standard_normal((n, m))
    for t in range(1, n):
        x[t] = rho * x[t - 1] + eps[t]
    return x


def ar1_var_mean(rho, n):
    s2 = 1.0 / (1 - rho * rho)
    return s2 / n * ((1 + rho) / (1 - rho) - 2 * rho * (1 - rho ** n) / (n * (1 - rho) ** 2))


# ------------------------------------------------------------------------------- the estimator
@pytest.mark.parametrize("rho,n", [(0.0, 512), (0.5, 512), (0.8, 1024), (0.9, 256)])
def test_gamma_method_on_ar1_series(rho, n):
    """The Γ-method error of the mean of 300 AR(1) series: rms(error) within 8 % of the exact
    standard deviation of the mean (300 series: the rms is known to ~4 %, plus the method's
    truncation bias ~exp(−W/τ)), τ_int within 12 % of (1+ρ)/(2(1−ρ)) on average (20 % for the
    short series N = 27 τ, where the subtracted mean biases Γ(0) low), and the scatter of the 300
    means over the rms error in [0.85, 1.15]."""
    x = ar1(rho, n, 300, seed=int(100 * rho) + n)
    se = E.autocorrelation_error(x)
    exact = math.sqrt(ar1_var_mean(rho, n))
    rms = math.sqrt(np.mean(se.error ** 2))
    assert abs(rms / exact - 1) < 0.08, (rms, exact)
    tau = 0.5 if rho == 0 else float(E.ar1_tau_int(rho))
    assert abs(np.mean(se.tau) / tau - 1) < (0.12 if n > 100 * tau else 0.2), (np.mean(se.tau), tau)
    np.testing.assert_allclose(se.neff, n / (2 * se.tau))
    assert 0.85 < x.mean(0).std(ddof=1) / rms < 1.15
    assert se.error.shape == (300,) and se.window.dtype.kind == "i"


def test_independent_series_reduce_to_the_standard_error():
    """τ_int = 1/2 for white noise: the error is the classic s/√N — on average within 3 %, each
    series within 15 % (the noise of the ~20 windowed lags, √(W/N) ≈ 7 %), N_eff ≈ N."""
    x = ar1(0.0, 4096, 50, seed=1)
    se = E.autocorrelation_error(x)
    classic = x.std(0, ddof=1) / math.sqrt(4096)
    np.testing.assert_allclose(se.error, classic, rtol=0.15)
    assert abs(np.mean(se.error / classic) - 1) < 0.03
    assert np.all(np.abs(se.tau - 0.5) < 0.1) and not np.any(se.too_short)
    assert np.all(se.window <= 25)


def test_error_of_the_error_and_tau_error_are_calibrated():
    """The quoted uncertainties of τ_int and of the error (Madras–Sokal) match their scatter over
    300 series to within a factor 1.5 either way (they are first-order formulas)."""
    x = ar1(0.8, 2048, 300, seed=5)
    se = E.autocorrelation_error(x)
    r_tau = se.tau.std() / np.mean(se.tau_err)
    r_err = se.error.std() / np.mean(se.error_err)
    assert 1 / 1.5 < r_tau < 1.5 and 1 / 1.5 < r_err < 1.5, (r_tau, r_err)


def test_too_short_flag():
    """A series shorter than its own correlation (ρ = 0.97: τ_int ≈ 33 on N = 200 samples) is
    flagged; a long, weakly correlated one is not; fewer than MIN_BLOCKS samples always are."""
    assert np.all(E.autocorrelation_error(ar1(0.97, 200, 20, seed=2)).too_short)
    assert not np.any(E.autocorrelation_error(ar1(0.5, 4096, 20, seed=3)).too_short)
    assert np.all(E.autocorrelation_error(ar1(0.0, E.MIN_BLOCKS - 1, 5, seed=4)).too_short)
    with pytest.warns(E.ShortRunWarning, match="chi"):
        assert E.warn_if_too_short({"a": np.array([False]), "chi": np.array([True])},
                                   {"a": np.array([50.0]), "chi": np.array([3.0])})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert not E.warn_if_too_short({"a": np.array([False])}, {"a": np.array([50.0])})


def test_constant_and_nan_series():
    x = np.ones((64, 2))
    x[:, 1] = np.nan
    se = E.autocorrelation_error(x)
    assert se.error[0] == 0 and se.tau[0] == 0.5 and np.isnan(se.error[1]) and not se.too_short[1]


def test_bad_input():
    with pytest.raises(ValueError, match="S must be > 0"):
        E.autocorrelation_error(np.zeros(10), S=0)
    with pytest.raises(ValueError, match="at least 2 samples"):
        E.autocorrelation_error(np.zeros(1))
    with pytest.raises(ValueError, match="groups"):
        E.ensemble_error(np.zeros(3), groups=[0, 1])
    with pytest.raises(ValueError, match="rho"):
        E.ar1_tau_int(1.0)
    with pytest.raises(ValueError, match="same length"):
        E.covariance(np.zeros(10), np.zeros(11))


def test_autocovariance_against_the_definition():
    x = ar1(0.6, 37, 2, seed=9)
    d = x - x.mean(0)
    ref = np.array([[np.dot(d[:37 - t, j], d[t:, j]) / (37 - t) for j in range(2)] for t in range(37)])
    np.testing.assert_allclose(E.autocovariance(x), ref, atol=1e-12)


def test_blocking_on_ar1():
    """Flyvbjerg–Petersen with the automatic level: within 15 % of the exact error of the mean
    (rms over 100 series of 2^13 samples, ρ = 0.8) and at a level with blocks longer than τ."""
    x = ar1(0.8, 8192, 100, seed=11)
    b = E.blocking_error(x)
    exact = math.sqrt(ar1_var_mean(0.8, 8192))
    assert abs(math.sqrt(np.mean(b.error ** 2)) / exact - 1) < 0.15
    assert np.all(2.0 ** b.level >= 4) and b.errors.shape[1:] == (100,)
    np.testing.assert_allclose(b.errors[0], x.std(0, ddof=1) / math.sqrt(8192))


def test_covariance_of_correlated_series():
    """y = c x + white noise: cov(x̄, ȳ) = c var(x̄) (exact AR(1) value; mean over 200 series within
    8 %); covariance(x, x) is the squared error; |r| <= 1; the matrix is positive semi-definite."""
    rho, n, c = 0.7, 1024, -0.6
    x = ar1(rho, n, 200, seed=12)
    y = c * x + ar1(0.0, n, 200, seed=13)
    cov = E.covariance(x, y)
    assert abs(np.mean(cov) / (c * ar1_var_mean(rho, n)) - 1) < 0.08
    np.testing.assert_allclose(E.covariance(x, x), E.autocorrelation_error(x).error ** 2, rtol=1e-12)
    ex, ey = E.autocorrelation_error(x).error, E.autocorrelation_error(y).error
    assert np.all(np.abs(cov) <= ex * ey * (1 + 1e-12))
    C, se = E.covariance_matrix(np.stack([x[:, 0], y[:, 0], x[:, 1]], 1))
    assert np.all(np.linalg.eigvalsh(C) > -1e-15) and np.allclose(np.diag(C), se.error ** 2)
    # broadcasting: a scalar estimate against per-species ones (trailing axis)
    assert E.covariance(x[:, 0], y[:, :3]).shape == (3,)


def test_delta_method_for_a_ratio():
    """θ = Σ A_b / Σ B_b over correlated blocks (A, B AR(1) around 2 and 4): the error of its
    pseudo-values matches the scatter of θ over 300 independent runs (within 12 %); for a linear
    estimator (the mean) the pseudo-values are the block values themselves."""
    n, m = 256, 300
    A = 2.0 + 0.3 * ar1(0.8, n, m, seed=21)
    B = 4.0 + 0.2 * ar1(0.8, n, m, seed=22) + 0.2 * (A - 2.0)
    errs, vals = [], []
    for j in range(m):
        sums = {"A": A[:, j], "B": B[:, j]}
        full, reps = E.delete_one_replicates(lambda s, nb: {"r": s["A"] / s["B"], "mean": s["A"] / nb}, sums)
        z = E.pseudo_values(full["r"], reps["r"])
        errs.append(float(E.autocorrelation_error(z).error))
        vals.append(float(full["r"]))
        if j == 0:
            np.testing.assert_allclose(E.pseudo_values(full["mean"], reps["mean"]), A[:, 0], rtol=1e-12)
    ratio = np.std(vals, ddof=1) / math.sqrt(np.mean(np.square(errs)))
    assert 0.88 < ratio < 1.12, ratio


def test_ensemble_error():
    v = np.array([[1.0, 2.0], [3.0, 2.5], [5.0, 9.0], [7.0, 1.0]])
    g = np.array([0, 0, 1, 0])
    e = E.ensemble_error(v, g)
    np.testing.assert_allclose(e[[0, 1, 3]], np.broadcast_to(np.std(v[[0, 1, 3]], 0, ddof=1), (3, 2)))
    assert np.all(np.isnan(e[2]))
    np.testing.assert_allclose(E.ensemble_error(v)[0], np.std(v, 0, ddof=1))


# ------------------------------------------------------------------ the measurement (synthetic)
def synthetic_result(E_members=3, B=64, rho=0.8, seed=0):
    """A Couette-like SimulationResult without a simulation: per cell a Maxwellian with
    u_x = g_b y and T = 1 + 0.02 y², the slope g_b of block b an AR(1) series around 1 (members
    0 and 1 with identical parameters, member 2 another wall speed)."""
    scene, params = dsmc.couette(alpha=0.5, wall_speed=[4.0, 4.0, 5.0][:E_members], length=8.0,
                                 particles=2000, cells=20, mass_ratio=2.0)
    C, S = scene.ncells, 10
    y = (np.arange(C) + 0.5) * 8.0 / C - 4.0
    g = 1.0 + 0.04 * ar1(rho, B, E_members * 2, seed=seed).T.reshape(E_members, 2, B)
    sums = {}
    for s, (name, N) in enumerate(zip(scene.species, scene.species_particles)):
        cnt = S * N / C
        ux = g[:, s, :, None] * y  # (E, B, C)
        T = (1 + 0.02 * y ** 2) * (1.5 if s else 1.0) * np.ones_like(ux)
        cols = {"1": np.full_like(ux, cnt), "x": cnt * ux, "y": 0 * ux, "z": 0 * ux, "xx": cnt * (ux ** 2 + T),
                "yy": cnt * T, "zz": cnt * T, "xy": -0.3 * cnt * T, "xz": 0 * ux, "yz": 0 * ux,
                "v2x": cnt * ux * (ux ** 2 + 5 * T), "v2y": -0.1 * cnt * y * T, "v2z": 0 * ux}
        sums[name] = np.stack([cols[c] for c in scene.sample_columns], -1)
    return dsmc.SimulationResult(scene=scene, params=params, columns=scene.sample_columns, sums=sums,
                                 samples_per_block=S, steps=2 * B * S * 5, transient=B * S * 5, wall_time=1.0)


def test_measure_uses_the_correlation_analysis():
    """measure(): every ``<name>_err`` is the Γ-method error of the field's block pseudo-values,
    ``<name>_neff`` = B/(2τ_int), the covariances the fit reads (cov_a_gamma, cov_a_chi) are
    the analysis' covariances (and |r| <= 1), ``<name>_ens_err`` is the scatter of the members with
    identical parameters (NaN for the lone member), and the new fields reach rows()."""
    r = synthetic_result()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", E.ShortRunWarning)
        m = dsmc.measure(r)
    for k in ("a", "chi", "eta", "N1"):
        z = E.pseudo_values(np.asarray(getattr(m, k)), m.replicates[k], axis=1)
        se = [E.autocorrelation_error(z[i]) for i in range(3)]
        np.testing.assert_allclose(getattr(m, k + "_err"), [s.error for s in se], rtol=1e-12)
        np.testing.assert_allclose(getattr(m, k + "_neff"), [s.neff for s in se], rtol=1e-12)
    assert np.all(m.a_neff < 64 / 2)  # correlated slopes: fewer effective samples than blocks
    np.testing.assert_allclose(m.covariance("a", "chi"), m.cov_a_chi)
    np.testing.assert_allclose(m.covariance("a", "a"), m.a_err ** 2, rtol=1e-12)
    assert np.all(np.abs(m.cov_a_gamma) <= m.a_err * m.gamma_err * (1 + 1e-12))
    np.testing.assert_allclose(m.a_ens_err[:2], np.std(m.a[:2], ddof=1))
    assert np.isnan(m.a_ens_err[2]) and m.chi_ens_err.shape == (3,)  # scalar tracer: no species axis
    row = m.rows()[0]
    assert {"a_neff", "a_ens_err", "chi_neff", "chi_ens_err"} <= set(row)
    assert all(isinstance(x, np.ndarray) for x in jax.tree_util.tree_leaves(m))
    one = m.member(2)
    assert one.a_neff.shape == ()


def test_measure_warns_when_the_run_is_too_short():
    """Strongly correlated slopes (ρ = 0.97 on 64 blocks) cannot give their own error: a
    ShortRunWarning naming a; 8 blocks: too few blocks for any field."""
    with pytest.warns(E.ShortRunWarning, match=r"\ba \(N_eff"):
        dsmc.measure(synthetic_result(rho=0.97))
    r = synthetic_result(B=8, rho=0.0)
    with pytest.warns(E.ShortRunWarning, match="too short"):
        m = dsmc.measure(r)
    assert np.all(np.isfinite(m.a_err))


@pytest.mark.slow  # 9 s
def test_compare_with_theory_error_is_the_same_analysis():
    """The error of DSMC − theory at the measured a comes from the same analysis: for η* it is the
    Γ-method error of the pseudo-values of the replicates η_b − η_th(a_b) (theory at each
    replicate's a, so the error of a and its correlation with η* are in it)."""
    r = synthetic_result(E_members=1)
    r = dataclasses.replace(r, params=r.params.member(0), sums={k: v[0] for k, v in r.sums.items()})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", E.ShortRunWarning)
        m = dsmc.measure(r)
    c = dsmc.compare_with_theory(m)
    assert np.isfinite(c.difference_err["eta"]) and c.difference_err["eta"] > 0
    import jaxcouette as jc
    a_all = np.concatenate([[float(m.a)], m.replicates["a"]])
    th = np.asarray(jc.solve_gas(a_all, alpha=0.5, model="gk", errors="nan").eta)
    z = E.pseudo_values(float(m.eta) - th[0], m.replicates["eta"] - th[1:])
    np.testing.assert_allclose(c.difference_err["eta"], E.autocorrelation_error(z).error, rtol=1e-10)


# ------------------------------------------------------------------------------ slow: coverage
@pytest.mark.slow
def test_replicate_coverage_of_the_reported_errors():
    """64 independent members of one state (Couette, gk, α = α12 = 0.5, μ = 2, U_w = 7, L = 4 — a
    narrow channel, whose slow modes decorrelate in ~50 steps; 500 particles per species, 25 cells,
    i.e. 20 per cell; 1500 transient steps, then 5000 sampled steps in 200 blocks): the scatter of
    the members over the rms reported error of a, γ, χ, η*, N1 lies in [0.8, 1.25] (issue 25's
    goal; the ratio of 64 members is itself uncertain by ±9 %), and the ensemble error is the
    scatter. The first 1000 sampled steps of the same runs are too short for their own error
    (README_DSMC "Error bars"): measure() says so, with τ_int, for the ensemble."""
    E_m = 64
    scene, params = dsmc.couette(alpha=0.5, wall_speed=[7.0] * E_m, length=4.0, particles=500,
                                 mass_ratio=2.0, cells=25, dt=0.01)
    r = dsmc.simulate(scene, params, key=23, steps=6500, transient=1500, blocks=200)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", E.ShortRunWarning)
        m = dsmc.measure(r)
    ratios = {}
    for k in ("a", "gamma", "chi", "eta", "N1"):
        v = np.asarray(getattr(m, k), float).reshape(E_m, -1)[:, 0]
        e = np.asarray(getattr(m, k + "_err"), float).reshape(E_m, -1)[:, 0]
        ratios[k] = np.std(v, ddof=1) / np.sqrt(np.mean(e ** 2))
        np.testing.assert_allclose(np.asarray(getattr(m, k + "_ens_err")).reshape(E_m, -1)[:, 0],
                                   np.std(v, ddof=1))
    print("scatter / rms error:", {k: round(float(x), 3) for k, x in ratios.items()})
    assert all(0.8 <= x <= 1.25 for x in ratios.values()), ratios
    short = dataclasses.replace(r, sums={k: v[:, :40] for k, v in r.sums.items()}, steps=2500)
    with pytest.warns(E.ShortRunWarning, match=r"τ_int [0-9.]+ blocks = [0-9]+ steps"):
        dsmc.measure(short)


def test_covariance_matrix_is_positive_definite():
    """A windowed covariance matrix need not be positive definite (here three nearly collinear
    series with different correlation times); the returned one is, with the components' own
    errors on the diagonal, and an already positive-definite correlation is left unchanged."""
    rng = np.random.default_rng(3)
    x = ar1(0.9, 200, 1, seed=31)[:, 0]
    X = np.column_stack([x, x + 0.05 * rng.standard_normal(200), -x + ar1(0.5, 200, 1, seed=32)[:, 0]])
    C, se = E.covariance_matrix(X)
    assert np.linalg.eigvalsh(C / np.outer(se.error, se.error)).min() > 0
    np.testing.assert_allclose(np.diag(C), se.error ** 2)
    np.linalg.cholesky(C)
    r = np.array([[1.0, 0.3], [0.3, 1.0]])
    assert np.array_equal(E.positive_definite_correlation(r), r)
    bad = np.array([[1.0, 0.99, -0.99], [0.99, 1.0, 0.99], [-0.99, 0.99, 1.0]])
    fixed = E.positive_definite_correlation(bad)
    assert np.linalg.eigvalsh(fixed).min() > 0 and np.allclose(np.diag(fixed), 1)
