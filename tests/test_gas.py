"""solve_gas and friends: reference tables, limits, identities, gradients, transforms, bad input."""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

import jaxcouette as jc
from jaxcouette.ffunctions import f_moments, pv_imaginary_part

import reference_data as ref

GAS_COLS = ["gamma", "eta", "Pyy", "Pzz", "Pxx", "N", "M", "kappa", "phi"]


def _table(tab, skip_first=False):
    cols = tab["columns"]
    rows = tab["rows"][1:] if skip_first else tab["rows"]
    return {c: np.array([r[cols.index(c)] for r in rows]) for c in cols}


@pytest.mark.parametrize(
    "name", ["GAS_GK_ALPHA0_5_BY_A", "GAS_ELASTIC_BY_A", "GAS_GK_ALPHA0_5_BY_GAMMA", "GAS_ELASTIC_BY_GAMMA"]
)
def test_reference_tables(name):
    """THEORY §10.3-10.4 (both branches; the critical-point row is tested separately)."""
    tab = getattr(ref, name)
    t = _table(tab, skip_first=name == "GAS_GK_ALPHA0_5_BY_GAMMA")
    sol = jc.solve_gas(t["a"], z=tab["z"])
    assert np.all(sol.converged)
    for c in GAS_COLS:
        v = np.asarray(getattr(sol, c))
        r = t[c]
        tol = 1e-8 if c in ("kappa", "phi") else 1e-9
        scale = np.maximum(np.abs(r), 1e-3)  # gamma = 0 and M = 0 rows
        assert np.all(np.abs(v - r) <= tol * scale), (c, v, r)


def test_presets_gamma_at_a():
    for row in ref.CHECKS["gamma_at_a"]:
        sol = jc.solve_gas(row["a"], alpha=row["alpha"], model=row["preset"])
        assert abs(float(sol.gamma) - row["gamma"]) < 1e-10 * row["gamma"]


def test_threshold_table():
    """THEORY §10.2: a_th, USF values, S_th, kappa_th, phi_th and the critical points."""
    cols = ref.THRESHOLD["columns"]
    for row in ref.THRESHOLD["rows"]:
        r = dict(zip(cols, row))
        z = r["z"]
        assert abs(float(jc.threshold_shear(z)) - r["a_th"]) < 1e-9 * max(r["a_th"], 1)
        sol = jc.solve_gas(r["a_th"], z=z) if z > 0 else jc.solve_gas(0.0, z=0.0)
        a_th = float(sol.a_th)
        assert abs(float(sol.gamma)) < 1e-9
        s = jc.solve_gas(a_th, z=z)  # exactly at threshold
        assert abs(float(s.gamma)) < 1e-15  # rounding of a_th^2
        for c, k in (("eta", "eta_th"), ("Pyy", "Pyy_th"), ("Pzz", "Pyy_th"), ("Pxx", "Pxx_th"), ("N", "N_th"),
                     ("kappa", "kappa_th"), ("phi", "phi_th")):
            assert abs(float(getattr(s, c)) - r[k]) < 2e-10 * max(abs(r[k]), 1e-2), (c, float(getattr(s, c)), r[k])
        assert abs(float(s.M)) < 1e-15
        assert abs(float(jc.threshold_slope(z)) - r["S_th"]) < 1e-8 * r["S_th"]
        if r["gamma_c"] is not None:
            gc, ac = jc.critical_point(z)
            # the spec's γ_c carry ~1e-9 absolute errors (two rows with the same z = 0.25 differ by
            # 2.2e-9); a_c (a flat minimum value) is accurate
            assert abs(float(gc) - r["gamma_c"]) < 3e-9
            assert abs(float(ac) - r["a_c"]) < 1e-11


@pytest.mark.parametrize("z", [0.1, 0.25, 0.5, 0.8333333333333334, 2.0])
def test_critical_point_is_stationary(z):
    """γ_c is where ∂γ a² = 0 (refined by Newton after the golden section: to ~1e-13, not the
    ~1e-9 that comparing values of a flat function gives); default and precise rules agree."""
    gc, ac = jc.critical_point(z)
    gcp, acp = jc.critical_point(z, rule="precise")
    slope = jax.jvp(lambda g: jc.gas_a2(g, z), (gc,), (jnp.ones_like(gc),))[1]
    curv = jax.jvp(lambda g: jax.jvp(lambda x: jc.gas_a2(x, z), (g,), (jnp.ones_like(g),))[1], (gc,), (jnp.ones_like(gc),))[1]
    assert float(curv) > 0
    assert abs(float(slope)) / float(curv) < 1e-12  # Newton distance to the true stationary point
    assert abs(float(gc - gcp)) < 1e-12 and abs(float(ac - acp)) < 1e-13


def test_exact_threshold_values():
    assert abs(float(jc.threshold_shear(jc.zeta_over_nu(0.5))) ** 2 - 75 / 128) < 1e-15
    assert abs(float(jc.threshold_shear(jc.zeta_over_nu(0.5, "viscosity"))) ** 2 - 1445 / 1152) < 1e-14
    # 'viscosity' at alpha = 0.7 has the z of 'gk' at 0.5
    assert abs(float(jc.zeta_over_nu(0.7, "viscosity")) - 0.25) < 1e-15


def test_elastic_small_shear():
    """THEORY §5.6: a² = 5γ + O(γ²), η* = 1 - 18a²/5, P_yy = 1 - 6a²/5, N = 14a²/5, M = 4a²/5."""
    a = 1e-3
    s = jc.solve_gas(a, alpha=1.0)
    assert abs(float(s.gamma) / (a**2 / 5) - 1) < 1e-4
    a2 = a**2
    for c, v in (("eta", 1 - 3.6 * a2), ("Pyy", 1 - 1.2 * a2), ("N", 2.8 * a2), ("M", 0.8 * a2)):
        assert abs(float(getattr(s, c)) - v) < 1e-3 * a2 * 5, c
    assert abs(float(s.kappa) - 1) < 1e-4
    z0 = jc.solve_gas(0.0, alpha=1.0)
    assert float(z0.gamma) == 0.0 and float(z0.eta) == 1.0


def test_energy_identity_and_F_forms():
    """5γκ* = a²η* - 3z/2 on the curve; the F-form of Q_x away from γ = 0 (THEORY §5.4)."""
    z = 0.25
    a = jnp.array([0.62, 0.68, 0.9, 1.5, 3.0])
    s = jc.solve_gas(a, z=z)
    lhs = 5 * s.gamma * s.kappa
    rhs = a**2 * s.eta - 1.5 * z
    np.testing.assert_allclose(lhs, rhs, rtol=1e-9, atol=1e-13)
    g = s.gamma
    F0, F1 = f_moments(g, jnp.full_like(g, z), (0, 1), (0, 1, 2, 3))
    F00, F01 = F0[:, 0], F0[:, 1]
    F10, F11, F12, F13 = (F1[:, i] for i in range(4))
    Qx = -(1 / (2 * g)) * (4 * ((1 + z) * F01 - F00) + (1 + z) * F11 - F10 + a**2 * ((1 + z) * F13 - 3 * F12))
    np.testing.assert_allclose(a * Qx / 5, s.phi, rtol=1e-8)


def test_ambiguity_table():
    """THEORY §6: |Im P_zz/p| / |F_00| of the principal-value branch, to the 3 digits given."""
    cols = ref.AMBIGUITY_GK["columns"]
    for row in ref.AMBIGUITY_GK["rows"]:
        z = row[1]
        for c, v in zip(cols[2:], row[2:]):
            g = float(c.split("=")[1])
            F00 = float(jc.F0m(g, z, 0))
            got = float(pv_imaginary_part(g, z)) / abs(F00)
            assert abs(got - v) < 0.006 * v, (z, g, got, v)


# ---------------------------------------------------------------- gradients
def test_implicit_gradient_matches_formula():
    z = 0.25
    a = jnp.array([0.65, 1.0, 2.0])
    g = jc.solve_gas(a, z=z).gamma
    dg = jax.vmap(jax.grad(lambda aa: jc.solve_gas(aa, z=z).gamma))(a)
    slope = jax.vmap(jax.grad(lambda gg: jc.gas_a2(gg, z)))(g)
    np.testing.assert_allclose(dg, 2 * a / slope, rtol=1e-12)


def test_check_grads_solve_gas():
    """Both branches at once (a = 0.7 < a_th, 1.3 > a_th), second order forward, first reverse."""

    @jax.jit
    def f(aa, al):
        s = jc.solve_gas(aa * jnp.array([0.7, 1.3]), alpha=al)
        return jnp.concatenate([s.gamma, s.eta, s.N, s.M, s.kappa, s.phi])

    check_grads(f, (1.0, 0.5), order=2, modes=("fwd",), atol=1e-6, rtol=1e-5, eps=1e-6)
    check_grads(f, (1.0, 0.5), order=1, modes=("rev",), atol=1e-6, rtol=1e-5, eps=1e-6)


def test_gradient_vs_finite_difference_z():
    z, a, h = 0.3, 1.1, 1e-6
    f = lambda zz: jc.solve_gas(a, z=zz).eta
    v = f(jnp.array([z + h, z - h]))
    fd = float(v[0] - v[1]) / (2 * h)
    assert abs(float(jax.grad(f)(z)) - fd) < 1e-7


def test_gradient_at_elastic_and_threshold():
    # alpha = 1 (z = 0): derivative in alpha exists and is finite
    d = jax.grad(lambda al: jc.solve_gas(0.5, alpha=al).gamma)(1.0)
    assert np.isfinite(d)
    # at a = a_th both one-sided derivatives agree (gamma is smooth through threshold)
    z = 0.25
    ath = float(jc.threshold_shear(z))
    dg = jax.grad(lambda aa: jc.solve_gas(aa, z=z).gamma)
    assert abs(float(dg(ath * (1 + 1e-9))) - float(dg(ath * (1 - 1e-9)))) < 1e-6


# ---------------------------------------------------------------- transforms
def test_jit_vmap_grad_agree():
    a = jnp.linspace(0.62, 2.0, 7)
    plain = jc.solve_gas(a, alpha=0.5)
    one = np.array([float(jc.solve_gas(float(x), alpha=0.5).eta) for x in a[::3]])
    np.testing.assert_allclose(plain.eta[::3], one, rtol=1e-13)
    jitted = jax.jit(lambda x: jc.solve_gas(x, alpha=0.5))(a)
    vm = jax.vmap(lambda x: jc.solve_gas(x, alpha=0.5))(a)
    for c in GAS_COLS:
        np.testing.assert_allclose(getattr(jitted, c), getattr(plain, c), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(getattr(vm, c), getattr(plain, c), rtol=1e-12, atol=1e-15)
    gv = jax.vmap(jax.grad(lambda x: jc.solve_gas(x, alpha=0.5).eta))(a)
    g1 = jax.jit(jax.grad(lambda x: jc.solve_gas(x, alpha=0.5).eta))
    np.testing.assert_allclose(gv[::3], [float(g1(x)) for x in a[::3]], rtol=1e-11)
    # vmap over alpha as well
    al = jnp.array([0.3, 0.6, 0.9])
    va = jax.vmap(lambda x: jc.solve_gas(1.2, alpha=x).gamma)(al)
    np.testing.assert_allclose(va, jc.solve_gas(1.2, alpha=al).gamma, rtol=1e-12)


def test_large_batch_sweep():
    a = jnp.linspace(0.61, 3.0, 10_000)
    s = jax.jit(lambda x: jc.solve_gas(x, alpha=0.5))(a)
    assert s.gamma.shape == (10_000,) and bool(jnp.all(s.converged))
    assert bool(jnp.all(jnp.diff(s.gamma) > 0))


# ---------------------------------------------------------------- bad input and no-solution
def test_below_critical_shear():
    z = 0.25
    with pytest.raises(ValueError, match="a_c"):
        jc.solve_gas(0.5, z=z)
    s = jc.solve_gas(jnp.array([0.5, 0.7]), z=z, errors="nan")
    assert not bool(s.converged[0]) and np.isnan(s.gamma[0]) and np.isnan(s.eta[0])
    assert bool(s.converged[1])
    sj = jax.jit(lambda a: jc.solve_gas(a, z=z))(0.5)
    assert not bool(sj.converged) and np.isnan(sj.gamma)


def test_bad_input_errors():
    with pytest.raises(ValueError, match="alpha"):
        jc.solve_gas(1.0, alpha=1.5)
    with pytest.raises(ValueError, match="alpha"):
        jc.solve_gas(1.0, alpha=0.0)
    with pytest.raises(ValueError, match="a must"):
        jc.solve_gas(-1.0, alpha=0.5)
    with pytest.raises(ValueError, match="z must"):
        jc.solve_gas(1.0, z=-0.1)
    with pytest.raises(ValueError, match="finite"):
        jc.solve_gas(float("nan"), alpha=0.5)
    with pytest.raises(ValueError, match="exactly one"):
        jc.solve_gas(1.0, alpha=0.5, z=0.25)
    with pytest.raises(ValueError, match="model"):
        jc.solve_gas(1.0, alpha=0.5, model="hard-spheres")
    with pytest.raises(jc.PrecisionError):
        jc.solve_gas(jnp.float32(1.0), alpha=0.5)


def test_nan_policy_under_jit():
    f = jax.jit(lambda a, al: jc.solve_gas(a, alpha=al))
    for a, al in ((-1.0, 0.5), (1.0, 1.5), (jnp.nan, 0.5), (1.0, jnp.inf)):
        s = f(a, al)
        assert not bool(s.converged) and np.isnan(s.gamma) and np.isnan(s.eta)


def test_critical_for_dedupes_and_matches_critical_point():
    """Concrete solves compute (γ_c, a_c²) once per distinct z (outside the solve programs):
    same values as critical_point element by element, NaN/negative z get a placeholder."""
    from jaxcouette.gas import critical_for

    z = np.array([[0.25, 0.1, 0.25], [0.5, 0.1, 0.25]])
    gc, a2c = critical_for(z, "default")
    assert gc.shape == z.shape
    for zi, g, a2 in zip(z.ravel(), np.asarray(gc).ravel(), np.asarray(a2c).ravel()):
        g_ref, a_ref = jc.critical_point(zi)
        assert g == float(g_ref) and abs(a2 - float(a_ref) ** 2) <= 1e-15 * a2
    gc, a2c = critical_for(np.array([0.25, np.nan, -1.0]), "default")
    assert np.all(np.isfinite(np.asarray(gc)))
    # a concrete grid a x z agrees with the traced (jit) path, which computes them inline
    a = np.linspace(0.7, 2.0, 5)[:, None]
    zs = np.array([0.1, 0.25, 0.5])[None, :]
    conc = jc.solve_gas(a, z=zs, errors="nan")
    jit = jax.jit(lambda a, z: jc.solve_gas(a, z=z, errors="nan"))(a, zs)
    np.testing.assert_allclose(np.asarray(conc.gamma), np.asarray(jit.gamma), rtol=1e-14, atol=1e-17)
    np.testing.assert_allclose(np.asarray(conc.a_c), np.asarray(jit.a_c), rtol=1e-14)
