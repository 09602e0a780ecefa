"""solve_impurity: 30-digit references, spec tables, limits, closed forms, gradients, transforms,
result codes, bad input.

References: tests/references/mp30_gamma_chi.json (30-digit mpmath, several μ, ω, α12 ≠ α, both
presets and branches), docs/theory.md §10.5–10.6 tables (tests/reference_data.py), and the SciPy script
of tests/references/reference.py for a user-defined collision model.
"""
import json
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

import jaxcouette as jc
import reference as mpref

import programs
import reference_data as ref

MP30 = json.loads((pathlib.Path(__file__).parent / "references" / "mp30_gamma_chi.json").read_text())

S = programs.impurity  # jit(solve_impurity) on up to 24 points, one compiled program


def _table(tab):
    cols = tab["columns"]
    return {c: np.array([r[cols.index(c)] for r in tab["rows"]]) for c in cols}


@pytest.mark.parametrize("rule", ["default", pytest.param("precise", marks=pytest.mark.slow)])  # precise: 18 s
@pytest.mark.parametrize("model", ["gk", "viscosity"])
def test_mp30_chi_and_rheology(model, rule):
    """χ(a), η1*, N1, M1 against 30-digit mpmath (relative; absolute below 0.01): "precise" to
    1e-13; "default" to 1e-12 on the γ >= 0 branch and 3e-12 on γ < 0 (measured 1.1e-12, M1 at
    α = 0.7, μ = 0.2, a = 0.5: the default rule's principal-value accuracy, as for the gas)."""
    rows = [r for r in MP30["chi"] if r["model"] == model]
    f = lambda k: np.array([r[k] for r in rows])  # noqa: E731
    s = jc.solve_impurity(f("a"), alpha=f("alpha"), alpha12=f("alpha12"), mass_ratio=f("mass_ratio"),
                          size_ratio=f("size_ratio"), model=model, rule=rule)
    assert np.all(np.asarray(s.converged))
    upper = np.asarray(s.gas.gamma) >= 0
    tol = np.where(upper, 1e-12, 3e-12) if rule == "default" else 1e-13
    for k, got in (("gamma", s.gas.gamma), ("chi", s.chi), ("eta1", s.eta1), ("N1", s.N1), ("M1", s.M1)):
        want = np.array([float(r[k]) for r in rows])
        err = np.abs(np.asarray(got) - want) / np.maximum(np.abs(want), 1e-2)
        assert np.all(err <= tol), (k, err.max())


def test_reference_tables_mu2():
    """docs/theory.md §10.5 ("gk", α = α12 = 0.5, ω = 1, μ = 2), both branches, to 1e-9 (κ1, φ1: 1e-8)."""
    for tab in (ref.IMPURITY_GK_ALPHA0_5_MU2_BY_GAMMA, ref.IMPURITY_GK_ALPHA0_5_MU2_BY_A):
        t = _table(tab)
        s = S(t["a"])
        assert np.all(s.converged)
        for c, att in (("chi", "chi"), ("beta", "beta"), ("z1", "z1"), ("tau", "tau"), ("gamma_t", "gamma_t"),
                       ("a_t", "a_t"), ("z_t", "z_t"), ("eta1", "eta1"), ("N1", "N1"), ("M1", "M1"),
                       ("Pyy1", "Pyy1"), ("Pzz1", "Pzz1"), ("Pxx1", "Pxx1"), ("kappa1", "kappa1"), ("phi1", "phi1")):
            tol = 1e-8 if c in ("kappa1", "phi1") else 1e-9
            v = np.asarray(getattr(s, att))
            scale = np.maximum(np.abs(t[c]), 1e-2)
            assert np.all(np.abs(v - t[c]) <= tol * scale), (c, v, t[c])


def test_gamma0_closed_forms():
    """docs/theory.md §7.5 / §10.6: impurity at a = a_th."""
    r = ref.IMPURITY_GAMMA0_GK_ALPHA0_5_MU2
    s = jax.tree_util.tree_map(lambda x: x[0], S([float(jc.threshold_shear(z=0.25))]))
    for k in ("chi", "beta", "z1", "tau", "a_t", "z_t", "eta1", "N1", "Pyy1", "Pzz1", "Pxx1", "kappa1", "phi1"):
        assert abs(float(getattr(s, k)) - r[k]) < 1e-11 * max(abs(r[k]), 1), k
    assert abs(float(s.M1)) < 1e-14
    # the closed form chi = tau beta/(beta+z1) [1 + (2/3) a_th^2/(beta+z1)^2]
    b, z1, tau, chi = float(s.beta), float(s.z1), float(s.tau), float(s.chi)
    assert abs(chi - tau * b / (b + z1) * (1 + (2 / 3) * r["a_th"] ** 2 / (b + z1) ** 2)) < 1e-13


@pytest.mark.parametrize("model", ["gk", "viscosity"])
def test_identical_impurity_is_the_gas(model):
    """μ = ω = 1, α12 = α: χ = 1 and the impurity rheology equals the gas's, on both branches."""
    cp = jc.critical_point(alpha=0.5, model=model)
    a = jnp.array([float(cp.a_c) * 1.02, float(cp.a_th) * 0.97, 1.3, 2.5])
    s = S(a, mu=1.0) if model == "gk" else jc.solve_impurity(a, alpha=0.5, mass_ratio=1.0, model=model)
    assert np.all(s.converged)
    assert float(s.gas.gamma[0]) < 0 < float(s.gas.gamma[2])
    np.testing.assert_allclose(s.chi, 1.0, rtol=0, atol=2e-14)
    for i1, g in (("eta1", "eta"), ("N1", "N"), ("M1", "M"), ("Pyy1", "Pyy"), ("kappa1", "kappa"), ("phi1", "phi")):
        np.testing.assert_allclose(getattr(s, i1), getattr(s.gas, g), rtol=5e-12, atol=1e-14, err_msg=i1)


def test_elastic_non_equipartition():
    """α = α12 = 1: χ → 1 as a → 0, χ ≠ 1 at finite shear (μ = 2)."""
    s = S([1e-4, 0.5, 1.5], alpha=1.0)
    chi = np.asarray(s.chi)
    assert abs(chi[0] - 1) < 1e-6
    assert chi[1] - 1 > 1e-3 and chi[2] > chi[1]


def test_homogeneous_cooling_ratio_of_the_laws():
    """docs/theory.md §2: β(1 - τ/χ) + z1 = z at χ_HCS = 1.4453358690 for every preset (μ = 2, α = α12 = 0.5)."""
    chi = ref.CHECKS["chi_HCS_alpha0.5_mu2_omega1"]
    for model in ("gk", "viscosity"):
        b, z1, tau = jc.impurity_rates(chi, alpha=0.5, mass_ratio=2.0, model=model)
        z = float(jc.zeta_over_nu(0.5, model=model))
        assert abs(float(b * (1 - tau / chi) + z1) - z) < 1e-9


def test_viscosity_pole():
    """'viscosity': β + z1 = 0 at χ_pole ≈ 0.080 (μ = 2); R is -inf below it; the root lies above."""
    chis = jnp.geomspace(0.01, 0.2, 400)
    b, z1, _ = jc.impurity_rates(chis, alpha=0.5, mass_ratio=2.0, model="viscosity")
    pole = float(chis[np.argmax(np.asarray(b + z1) > 0)])
    assert abs(pole - 0.080) < 0.002
    R = jc.impurity_residual(0.05, a=1.5, gamma=0.2, alpha=0.5, mass_ratio=2.0, model="viscosity")
    assert float(R) == -np.inf
    s = jc.solve_impurity(1.5, alpha=0.5, mass_ratio=2.0, model="viscosity")
    assert bool(s.converged) and float(s.chi) > pole


def test_custom_model_against_independent_reference():
    """A user-defined model (the ρ = 2 member of the preset family, z = 1 − α, written by hand as
    CustomModel laws) solves to the χ of the SciPy script's independent laws with ρ = 2 — and is
    far from the "gk" χ, so a model that ignored the custom laws would fail."""
    def laws(chi, *, alpha, alpha12, mass_ratio, size_ratio):
        mu = mass_ratio
        size = ((1 + size_ratio) / 2) ** 2
        speed = jnp.sqrt((1 + chi / mu) / 2)
        beta = (1 + alpha12) / (1 + alpha) * size * speed
        z1_gk = (1 - alpha12**2) / (1 + alpha) * size * speed * (1 + mu / chi) / (1 + mu) ** 2
        z1 = 2 * z1_gk + beta * 2 * mu * (1 - 1 / chi) / (1 + mu) ** 2
        return beta, z1, ((1 + mu**2) * chi + 2 * mu) / (1 + mu) ** 2

    custom = jc.CustomModel("rho2", lambda al: 1 - al, laws)
    a = np.array([1.2, 1.6])  # z = 0.5: a_c = 1.0752 < 1.2 < a_th = 1.2990 < 1.6 (both branches)
    s = jc.solve_impurity(a, alpha=0.5, alpha12=0.7, mass_ratio=3.0, model=custom)
    want = [mpref.chi_sp(float(x), 0.5, alpha=0.5, alpha12=0.7, mass_ratio=3.0, rho=2.0) for x in a]
    np.testing.assert_allclose(np.asarray(s.chi), want, rtol=1e-12)
    gk = S(a, alpha=0.5, alpha12=0.7, mu=3.0)
    assert np.all(np.abs(np.asarray(gk.chi) / np.asarray(s.chi) - 1) > 0.01)


# ---------------------------------------------------------------- gradients
ARGS = (1.0, 0.5, 0.7, 2.0, 1.3)  # a, alpha, alpha12, mu, omega


@pytest.mark.slow  # 35 s of compilation; forward mode of every output vs FD stays in the default suite
def test_check_grads_reverse_mode():
    """Reverse mode by check_grads through both nested roots (γ inside χ), on both branches
    (α = 0.5: a = 0.72 < a_th = 0.765 < 1.6), in all five parameters. Forward mode of every gas and
    impurity output is checked against finite differences (test_gas, test_jacfwd_all_parameters_vs_fd);
    reverse mode of the gas rheology and second order: tests/test_slow_gradients.py."""

    @jax.jit
    def f(a, al, al12, mu, om):
        s = jc.solve_impurity(a * jnp.array([0.72, 1.6]), alpha=al, alpha12=al12, mass_ratio=mu, size_ratio=om)
        return jnp.concatenate([s.chi, s.eta1, s.N1, s.M1])

    check_grads(f, ARGS, order=1, modes=("rev",), atol=1e-6, rtol=1e-5, eps=1e-6)


@pytest.mark.slow  # 22 s; the gradient through the gas root vs FD stays in the default tier
def test_jacfwd_all_parameters_vs_fd():
    """dχ, dη1*, dN1, dM1 / d(a, α, α12, μ, ω) by forward mode (vmap of the scalar solve) vs central
    differences of the jitted batched solve (h = 1e-6: error ~1e-12/h + h² ≈ 1e-6 relative at most)."""
    val, J = programs.impurity_derivatives(*ARGS)
    h = 1e-6
    P = np.array([[*ARGS[:i], ARGS[i] + sgn * h, *ARGS[i + 1:]] for i in range(5) for sgn in (1, -1)])
    s = S(P[:, 0], P[:, 1], P[:, 2], P[:, 3], P[:, 4])
    for k, name in enumerate(programs.IMP_OUT):
        v = np.asarray(getattr(s, name))
        for i in range(5):
            fd = (v[2 * i] - v[2 * i + 1]) / (2 * h)
            assert abs(J[i][0, k] - fd) < 2e-6 * max(1.0, abs(fd)), (i, name, J[i][0, k], fd)
    # the vmapped values equal the batched call
    plain = jc.solve_impurity(ARGS[0], alpha=ARGS[1], alpha12=ARGS[2], mass_ratio=ARGS[3], size_ratio=ARGS[4])
    np.testing.assert_allclose(val[0], [float(getattr(plain, k)) for k in programs.IMP_OUT], rtol=1e-13)


def test_gradient_through_gas_root_matches_fd():
    """dχ/dα includes the dependence through γ(a; α) (nested implicit roots), at fixed α12."""
    h = 1e-6
    v = S([1.3, 1.3], alpha=np.array([0.5 + h, 0.5 - h]), alpha12=0.5).chi
    fd = float(v[0] - v[1]) / (2 * h)
    _, J = programs.impurity_derivatives(1.3, alpha=0.5, alpha12=0.5)
    assert abs(J[1][0, 0] - fd) < 1e-7 * max(1, abs(fd))


# ---------------------------------------------------------------- transforms
def test_jit_and_broadcasting_agree():
    mus = np.array([0.5, 1.0, 2.0, 10.0])
    plain = jc.solve_impurity(1.2, alpha=0.5, mass_ratio=mus)  # un-jitted, batched by broadcasting
    viaS = S(np.full(4, 1.2), mu=mus)
    np.testing.assert_allclose(viaS.chi, plain.chi, rtol=1e-13)
    np.testing.assert_allclose(viaS.eta1, plain.eta1, rtol=1e-13)
    _, J = programs.impurity_derivatives(np.full(4, 1.2), mu=mus)  # vmap of the scalar solve
    assert np.all(np.isfinite(J[3]))


# ---------------------------------------------------------------- bad input
def test_bad_input():
    for kw, name in (
        (dict(mass_ratio=0.0), "mass_ratio"),
        (dict(mass_ratio=-1.0), "mass_ratio"),
        (dict(mass_ratio=2.0, size_ratio=0.0), "size_ratio"),
        (dict(mass_ratio=2.0, alpha12=1.2), "alpha12"),
        (dict(mass_ratio=2.0, alpha12=0.0), "alpha12"),
    ):
        with pytest.raises(ValueError, match=name):
            jc.solve_impurity(1.0, alpha=0.5, **kw)
    with pytest.raises(ValueError, match="alpha"):
        jc.solve_impurity(1.0, alpha=1.5, mass_ratio=2.0)
    with pytest.raises(ValueError, match="a_c"):
        jc.solve_impurity(0.3, alpha=0.5, mass_ratio=2.0)
    with pytest.raises(jc.PrecisionError):
        jc.solve_impurity(1.0, alpha=0.5, mass_ratio=jnp.float32(2.0))
    s = S([1.0], mu=-2.0)  # jitted: NaN policy
    assert not bool(s.converged[0]) and np.isnan(s.chi[0])
    assert int(s.result[0]) == jc.Result.INVALID_INPUT


def test_result_codes():
    """Why a point has no solution: below a_c (the gas's code), no admissible χ (a heavy impurity on
    the γ < 0 branch: R(χ) < 0 for every χ in [1e-3, 1e7], checked by a scan), or success."""
    R = jc.Result
    s = jc.solve_impurity(jnp.array([0.3, 0.7, 1.0]), alpha=0.5, mass_ratio=1e3, errors="nan")
    assert np.asarray(s.result).tolist() == [R.BELOW_CRITICAL, R.NO_ADMISSIBLE_CHI, R.SUCCESS]
    assert np.asarray(s.gas.result).tolist() == [R.BELOW_CRITICAL, R.SUCCESS, R.SUCCESS]
    np.testing.assert_array_equal(np.asarray(s.converged), np.asarray(s.result) == 0)
    with pytest.raises(ValueError, match="NO_ADMISSIBLE_CHI"):
        jc.solve_impurity(0.7, alpha=0.5, mass_ratio=1e3)
