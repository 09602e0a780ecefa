"""Threshold a_th, slope S_th and the critical point (γ_c, a_c): values, stationarity, implicit
derivatives, concrete de-duplication. References: docs/theory.md §10.2 / §6 tables (tests/reference_data.py)
and the SciPy script's independent critical point (tests/references/reference.py, critical_sp)."""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcouette as jc
import reference as mpref

import programs
import reference_data as ref


def test_threshold_table():
    """docs/theory.md §10.2: a_th, S_th and the critical points of both presets."""
    cols = ref.THRESHOLD["columns"]
    rows = [dict(zip(cols, r)) for r in ref.THRESHOLD["rows"]]
    z = np.array([r["z"] for r in rows])
    ath = np.asarray(jc.threshold_shear(z=z))
    S = np.asarray(jc.threshold_slope(z=z))
    cp = jc.critical_point(z=z)
    for i, r in enumerate(rows):
        assert abs(ath[i] - r["a_th"]) < 1e-9 * max(r["a_th"], 1)
        assert abs(S[i] - r["S_th"]) < 1e-8 * r["S_th"]
        if r["gamma_c"] is not None:
            # the spec's γ_c carry ~1e-9 absolute errors (two rows with the same z = 0.25 differ by
            # 2.2e-9); a_c (a flat minimum value) is accurate to its 12 digits
            assert abs(float(cp.gamma_c[i]) - r["gamma_c"]) < 3e-9, r
            assert abs(float(cp.a_c[i]) - r["a_c"]) < 1e-11, r
            assert bool(cp.a2_zero[i]) == (r["kind"] == "zero")
    assert np.all(np.asarray(cp.converged))
    assert float(cp.gamma_c[0]) == 0.0 and float(cp.a_c[0]) == 0.0  # elastic: no branch


def test_exact_threshold_values():
    assert abs(float(jc.threshold_shear(alpha=0.5)) ** 2 - 75 / 128) < 1e-15
    assert abs(float(jc.threshold_shear(alpha=0.5, model="viscosity")) ** 2 - 1445 / 1152) < 1e-14
    # 'viscosity' at alpha = 0.7 has the z of 'gk' at 0.5
    assert abs(float(jc.zeta_over_nu(0.7, model="viscosity")) - 0.25) < 1e-15


_a2_derivs = jax.jit(jax.vmap(lambda g, z: jnp.stack(
    jax.jvp(lambda x: jax.jvp(lambda y: jc.gas_a2(y, z=z), (x,), (1.0,))[1], (g,), (1.0,)))))


@pytest.mark.slow  # 9 s
def test_critical_point_is_stationary():
    """γ_c is where ∂γ a² = 0 (refined by Newton after the golden section: to ~1e-13, not the
    ~1e-9 that comparing values of a flat function gives); default and precise rules agree."""
    z = jnp.array([0.1, 0.25, 0.5, 0.8333333333333334, 2.0])
    cp = jc.critical_point(z=z)
    cpp = jc.critical_point(z=z, rule="precise")
    slope, curv = np.asarray(_a2_derivs(cp.gamma_c, z)).T
    assert np.all(curv > 0)
    assert np.all(np.abs(slope) / curv < 1e-12)  # Newton distance to the true stationary point
    assert np.all(np.abs(np.asarray(cp.gamma_c - cpp.gamma_c)) < 1e-12)
    assert np.all(np.abs(np.asarray(cp.a_c - cpp.a_c)) < 1e-13)


def test_critical_for_scatters_back_correctly():
    """Concrete calls compute the critical point once per *distinct* z and scatter it back: a grid
    with repeated, unsorted z (and the broadcast a × z solve) must give every element the critical
    point of its own z, as computed independently by the SciPy script (γ_c to its ~1e-8 accuracy
    on a flat minimum, a_c to 1e-10)."""
    z = np.array([[0.25, 0.1, 0.25], [0.5, 0.1, 0.35]])
    cp = jc.critical_point(z=z)
    assert cp.gamma_c.shape == z.shape
    for zi, g, ac in zip(z.ravel(), np.asarray(cp.gamma_c).ravel(), np.asarray(cp.a_c).ravel()):
        g_sp, ac_sp = mpref.critical_sp(float(zi))
        assert abs(g - g_sp) < 2e-8 and abs(ac - ac_sp) < 1e-10, (zi, g, g_sp, ac, ac_sp)
    # a concrete grid a × alpha (z = 0.1, 0.25, 0.35) agrees with the traced (jit) path, which
    # computes the critical point inline, point by point
    a = np.array([0.9, 2.0])[:, None]
    al = np.array([0.8, 0.5, 0.3])[None, :]
    conc = jc.solve_gas(a, alpha=al, errors="nan")
    A, AL = np.broadcast_arrays(a, al)
    jit = programs.gas(A.ravel(), AL.ravel())
    np.testing.assert_allclose(np.asarray(conc.a_c).ravel(), np.asarray(jit.a_c), rtol=1e-14)
    np.testing.assert_allclose(np.asarray(conc.gamma).ravel(), np.asarray(jit.gamma), rtol=1e-13)
    np.testing.assert_allclose(np.asarray(conc.a_c)[0], [mpref.critical_sp(v)[1] for v in (0.1, 0.25, 0.35)],
                               rtol=1e-10)


# d/dα of (γ_c, a_c) through the implicit rules, for both kinds (minimum; zero of a² for α > 0.856)
_crit_grad = jax.jit(jax.vmap(jax.jacfwd(
    lambda al: (lambda cp: jnp.stack([cp.gamma_c, cp.a_c]))(jc.critical_point(alpha=al)))))


def test_critical_point_derivatives_match_finite_differences():
    """dγ_c/dα and da_c/dα (stationarity condition, envelope theorem) vs central differences of
    the concrete solve (h = 1e-5: FD error ~ h² a''' ≈ 1e-9, rounding ~ 1e-13/h = 1e-8)."""
    al = np.array([0.3, 0.5, 0.8, 0.9])  # 0.9 (z = 0.05 < z*): γ_c = γ₀, a_c ≡ 0
    d = np.asarray(_crit_grad(jnp.asarray(al)))
    h = 1e-5
    cp_p, cp_m = jc.critical_point(alpha=al + h), jc.critical_point(alpha=al - h)
    fd_g = (np.asarray(cp_p.gamma_c) - np.asarray(cp_m.gamma_c)) / (2 * h)
    fd_a = (np.asarray(cp_p.a_c) - np.asarray(cp_m.a_c)) / (2 * h)
    np.testing.assert_allclose(d[:, 0], fd_g, rtol=2e-6, atol=1e-8)
    np.testing.assert_allclose(d[:, 1], fd_a, rtol=2e-6, atol=1e-8)
    assert d[3, 1] == 0.0 and abs(d[3, 0]) > 1e-3  # a_c ≡ 0 below z*, γ₀ moves
    assert np.all(d[:3, 1] < 0)  # a_c grows with inelasticity


@pytest.mark.slow  # 19 s; the critical-point derivatives stay (test_critical_point_derivatives_match_finite_differences)
def test_solve_gas_a_c_is_differentiable():
    """The issue's check: d/dα of solve_gas(1.0, alpha=α).a_c (forward mode through the solve; the
    field used to carry a silent stop_gradient, i.e. 0) matches finite differences."""
    g = float(programs.gas_derivatives(1.0, 0.5)[2][0, programs.GAS_OUT.index("a_c")])
    h = 1e-5
    fd = (float(jc.solve_gas(1.0, alpha=0.5 + h).a_c) - float(jc.solve_gas(1.0, alpha=0.5 - h).a_c)) / (2 * h)
    assert g != 0.0 and abs(g - fd) < 1e-8 * max(1.0, abs(fd)), (g, fd)


def test_a2_increasing_for_positive_gamma():
    """docs/theory.md §5.2: a²(γ) increases from a_th² with slope "≥ 3.3" on [0, 10], z in [0, 5/6].

    Measured minimum 3.2949 (z = 0, γ = 10; confirmed independently with SciPy quad), so the
    spec's 3.3 is a rounded bound: the test uses 3.29 (the solver's bracket relies on it)."""
    g = np.concatenate([[0.0], np.logspace(-4, 1, 15)])
    zs = np.array([0.0, 0.05, 0.25, 0.5, 5 / 6])
    G, Zs = (x.ravel() for x in np.meshgrid(g, zs))
    slope = np.asarray(_a2_derivs(jnp.asarray(G), jnp.asarray(Zs)))[:, 0]
    assert np.all(slope >= 3.29), slope.min()
    v = np.asarray(jc.gas_a2(jnp.asarray(G), z=jnp.asarray(Zs))).reshape(len(zs), len(g))
    assert np.all(np.diff(v, axis=1) > 0)
    assert np.allclose(v[:, 0], 1.5 * zs * (1 + zs) ** 2, rtol=1e-15, atol=1e-16)
    # SciPy cross-check of the measured minimum at z = 0, γ = 10 (central difference, h = 1e-4)
    sp = (mpref.a2_sp(10.0 + 1e-4, 0.0) - mpref.a2_sp(10.0 - 1e-4, 0.0)) / 2e-4
    assert abs(sp - 3.2949) < 1e-3 and abs(slope.min() - sp) < 1e-4


def test_bad_z_and_nan_policy():
    with pytest.raises(ValueError, match="z must lie in"):
        jc.critical_point(z=-0.1)
    with pytest.raises(ValueError, match="exactly one"):
        jc.threshold_shear(alpha=0.5, z=0.25)
    with pytest.raises(ValueError, match="alpha must lie in"):
        jc.threshold_slope(alpha=1.5)
    cp = jax.jit(lambda z: jc.critical_point(z=z))(jnp.array([0.25, jnp.nan, -1.0]))
    assert np.asarray(cp.result).tolist() == [jc.Result.SUCCESS, jc.Result.INVALID_INPUT, jc.Result.INVALID_INPUT]
    assert np.all(np.isnan(np.asarray(cp.a_c)[1:])) and math.isfinite(float(cp.a_c[0]))
