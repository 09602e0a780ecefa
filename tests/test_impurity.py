"""solve_impurity: reference tables, limits, closed forms, gradients, transforms, bad input."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

import jaxcouette as jc
from jaxcouette.impurity import impurity_residual

import reference_data as ref

solve = jax.jit(
    lambda a, al, al12, mu, om: jc.solve_impurity(a, alpha=al, alpha12=al12, mass_ratio=mu, size_ratio=om)
)
NB = 24  # every batched call below is padded to this length, so `solve` compiles once


def S(a, alpha=0.5, alpha12=None, mu=2.0, omega=1.0):
    """Batched forward solve through one compiled program; returns the solution for len(a) rows."""
    a = np.atleast_1d(np.asarray(a, float))
    n = a.size
    pad = lambda v: np.concatenate([np.broadcast_to(np.asarray(v, float), (n,)), np.full(NB - n, 1.0 if v is a else np.asarray(v, float).ravel()[0])])
    al12 = alpha if alpha12 is None else alpha12
    out = solve(*(jnp.asarray(pad(v)) for v in (a, alpha, al12, mu, omega)))
    return jax.tree_util.tree_map(lambda x: x[:n], out)


def _table(tab):
    cols = tab["columns"]
    return {c: np.array([r[cols.index(c)] for r in tab["rows"]]) for c in cols}


def test_reference_tables_mu2():
    """THEORY §10.5 ("gk", α = α12 = 0.5, ω = 1, μ = 2), both branches, to 1e-9 (κ1, φ1: 1e-8)."""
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
    """THEORY §7.5 / §10.6: impurity at a = a_th."""
    r = ref.IMPURITY_GAMMA0_GK_ALPHA0_5_MU2
    s = jax.tree_util.tree_map(lambda x: x[0], S([float(jc.threshold_shear(0.25))]))
    for k in ("chi", "beta", "z1", "tau", "a_t", "z_t", "eta1", "N1", "Pyy1", "Pzz1", "Pxx1", "kappa1", "phi1"):
        assert abs(float(getattr(s, k)) - r[k]) < 1e-11 * max(abs(r[k]), 1), k
    assert abs(float(s.M1)) < 1e-14
    # the closed form chi = tau beta/(beta+z1) [1 + (2/3) a_th^2/(beta+z1)^2]
    b, z1, tau, chi = float(s.beta), float(s.z1), float(s.tau), float(s.chi)
    assert abs(chi - tau * b / (b + z1) * (1 + (2 / 3) * r["a_th"] ** 2 / (b + z1) ** 2)) < 1e-13


@pytest.mark.parametrize("model", ["gk", "viscosity"])
def test_identical_impurity_is_the_gas(model):
    """μ = ω = 1, α12 = α: χ = 1 and the impurity rheology equals the gas's, on both branches."""
    z = float(jc.zeta_over_nu(0.5, model))
    _, ac = jc.critical_point(z)
    a = jnp.array([float(ac) * 1.02, float(jc.threshold_shear(z)) * 0.97, 1.3, 2.5])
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
    """THEORY §2: β(1 - τ/χ) + z1 = z at χ_HCS = 1.4453358690 for every preset (μ = 2, α = α12 = 0.5)."""
    chi = ref.CHECKS["chi_HCS_alpha0.5_mu2_omega1"]
    for model in ("gk", "viscosity"):
        b, z1, tau = jc.impurity_rates(chi, alpha=0.5, mass_ratio=2.0, model=model)
        z = float(jc.zeta_over_nu(0.5, model))
        assert abs(float(b * (1 - tau / chi) + z1) - z) < 1e-9


def test_viscosity_pole():
    """'viscosity': β + z1 = 0 at χ_pole ≈ 0.080 (μ = 2); R is -inf below it; the root lies above."""
    chis = jnp.geomspace(0.01, 0.2, 400)
    b, z1, _ = jc.impurity_rates(chis, alpha=0.5, mass_ratio=2.0, model="viscosity")
    pole = float(chis[np.argmax(np.asarray(b + z1) > 0)])
    assert abs(pole - 0.080) < 0.002
    R = impurity_residual(0.05, 1.5, 0.2, alpha=0.5, mass_ratio=2.0, model="viscosity")
    assert float(R) == -np.inf
    s = jc.solve_impurity(1.5, alpha=0.5, mass_ratio=2.0, model="viscosity")
    assert bool(s.converged) and float(s.chi) > pole


def test_custom_model_equals_preset():
    from jaxcouette.presets import GK

    custom = jc.CustomModel("mine", lambda al: (1 - al) / 2, lambda chi, al, al12, mu, om: GK.rates(
        chi, alpha=al, alpha12=al12, mu=mu, omega=om))
    a = np.array([0.7, 1.4])
    s1 = jc.solve_impurity(a, alpha=0.5, mass_ratio=3.0, model=custom)
    s2 = S(a, mu=3.0)
    np.testing.assert_allclose(s1.chi, s2.chi, rtol=1e-13)


# ---------------------------------------------------------------- gradients
ARGS = (1.0, 0.5, 0.7, 2.0, 1.3)  # a, alpha, alpha12, mu, omega


def test_check_grads_all_parameters():
    """Reverse mode by check_grads on both branches; forward mode (jacfwd) against central FD."""

    @jax.jit
    def f(a, al, al12, mu, om):
        s = jc.solve_impurity(a * jnp.array([0.9, 1.6]), alpha=al, alpha12=al12, mass_ratio=mu, size_ratio=om)
        return jnp.concatenate([s.chi, s.eta1, s.N1, s.M1])

    check_grads(f, ARGS, order=1, modes=("rev",), atol=1e-6, rtol=1e-5, eps=1e-6)


def test_jacfwd_all_parameters_vs_fd():
    """dχ, dη1*/d(a, α, α12, μ, ω) by forward mode vs central differences (through `S`)."""
    jac = jax.jit(jax.jacfwd(lambda *p: jnp.stack([
        (lambda s: jnp.stack([s.chi, s.eta1, s.N1]))(jc.solve_impurity(p[0], alpha=p[1], alpha12=p[2], mass_ratio=p[3], size_ratio=p[4]))
    ]), argnums=(0, 1, 2, 3, 4)))
    J = jac(*ARGS)
    h = 1e-6
    rows = []
    for i in range(5):
        for sgn in (1, -1):
            p = list(ARGS)
            p[i] = p[i] + sgn * h
            rows.append(p)
    P = np.array(rows)
    s = S(P[:, 0], P[:, 1], P[:, 2], P[:, 3], P[:, 4])
    for i in range(5):
        for k, name in enumerate(("chi", "eta1", "N1")):
            v = np.asarray(getattr(s, name))
            fd = (v[2 * i] - v[2 * i + 1]) / (2 * h)
            assert abs(float(J[i][0, k]) - fd) < 1e-6 * max(1.0, abs(fd)), (i, name, float(J[i][0, k]), fd)


def test_second_order_gradient():
    """d²χ/dμ² by nested implicit-function rules vs a central difference of the first derivative."""
    g1 = jax.jit(jax.vmap(jax.grad(lambda mu: jc.solve_impurity(1.2, alpha=0.6, mass_ratio=mu).chi)))
    g2 = jax.jit(jax.grad(jax.grad(lambda mu: jc.solve_impurity(1.2, alpha=0.6, mass_ratio=mu).chi)))
    h = 1e-5
    d = g1(jnp.array([2.0 + h, 2.0 - h]))
    assert abs(float(g2(2.0)) - float(d[0] - d[1]) / (2 * h)) < 1e-6


def test_gradient_through_gas_root_matches_fd():
    """dχ/dα includes the dependence through γ(a; α) (nested implicit roots)."""
    h = 1e-6
    v = S([1.3, 1.3], alpha=np.array([0.5 + h, 0.5 - h]), alpha12=0.5).chi
    fd = float(v[0] - v[1]) / (2 * h)
    g = jax.jit(jax.grad(lambda al: jc.solve_impurity(1.3, alpha=al, alpha12=0.5, mass_ratio=2.0).chi))(0.5)
    assert abs(float(g) - fd) < 1e-7 * max(1, abs(fd))


# ---------------------------------------------------------------- transforms
def test_jit_vmap_agree():
    mus = np.array([0.5, 1.0, 2.0, 10.0])
    plain = jc.solve_impurity(1.2, alpha=0.5, mass_ratio=mus)  # un-jitted, batched by broadcasting
    vm = jax.vmap(lambda m: jc.solve_impurity(1.2, alpha=0.5, mass_ratio=m))(jnp.asarray(mus))
    viaS = S(np.full(4, 1.2), mu=mus)
    for other in (vm, viaS):
        np.testing.assert_allclose(other.chi, plain.chi, rtol=1e-13)
        np.testing.assert_allclose(other.eta1, plain.eta1, rtol=1e-13)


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
