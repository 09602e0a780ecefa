"""F_{0,m}, F_{1,m}, heat-flux integrals: values against mpmath, identities, limits, gradients,
transforms, bad input. References: 30-digit mpmath (tests/references/reference.py, F_mp) and the 40-digit
table of docs/theory.md §10.1 (tests/reference_data.py)."""
import math

import jax
import jax.numpy as jnp
import mpmath
import numpy as np
import pytest
from jax.test_util import check_grads

import jaxcouette as jc
import reference as mpref
from jaxcouette.ffunctions import f_moments, heat_flux_integrals

import reference_data as ref

mpF = mpref.F_float_mp  # F_{k,m}(y, z) at 30 digits, rounded to float (cached)

# ---------------------------------------------------------------- regimes checked against mpmath
YS = [-0.05, -0.01, -1e-4, 1e-12, 1e-4, 0.05, 1.0, 10.0]
ZS = [0.0, 0.3, 3.0]
CASES = [(k, m, y, z) for y in YS for z in ZS for (k, m) in ((0, 0), (0, 4), (1, 2))]
HARD = [(0, 1, 1e3, 0.01), (1, 0, 1e3, 0.0), (0, 2, -0.05, 0.0), (1, 3, -0.2, 0.25), (0, 0, 5.0, 1e-7)]


def _tol_ok(v, r, rtol, atol=1e-14):
    return abs(v - r) <= max(rtol * abs(r), atol if abs(r) < 1e-4 else 0.0)


@pytest.mark.parametrize("k,m,y,z", CASES + HARD)
def test_against_mpmath_default(k, m, y, z):
    f = jc.F0m if k == 0 else jc.F1m
    r = mpF(k, m, y, z)
    v = float(f(y, z, m))
    in_target = -0.05 <= y <= 10 and 0 <= z <= 3
    rtol = 1e-10 if in_target else 1e-9
    assert _tol_ok(v, r, rtol), (v, r, abs(v - r) / max(abs(r), 1e-300))


@pytest.mark.parametrize("k,m,y,z", CASES[::2] + HARD)
def test_against_mpmath_precise(k, m, y, z):
    f = jc.F0m if k == 0 else jc.F1m
    r = mpF(k, m, y, z)
    v = float(f(y, z, m, rule="precise"))
    assert _tol_ok(v, r, 1e-13, 1e-15), (v, r, abs(v - r) / max(abs(r), 1e-300))


def test_spec_reference_table():
    """docs/theory.md §10.1 (40-digit quadrature): every tabulated F_{0,m}, F_{1,m}, m = 0..4."""
    cols = ref.F_FUNCTIONS["columns"]
    worst = 0.0
    for row in ref.F_FUNCTIONS["rows"]:
        y, z = row[0], row[1]
        for m in range(5):
            for k, f in ((0, jc.F0m), (1, jc.F1m)):
                r = row[cols.index(f"F{k}{m}")]
                v = float(f(y, z, m))
                worst = max(worst, abs(v - r) / abs(r))
    assert worst < 1e-11, worst


# ---------------------------------------------------------------- identities and limits
def J(m, n, z):
    """J_{m,n}(z) = int e^{-(1+z)w} w^m sigma^n dw (docs/theory.md §4.3), z = 0 value (m+n)!."""
    if z == 0:
        return math.factorial(m + n)
    return (2 / z) ** n * math.factorial(m) * sum(
        math.comb(n, r) * (-1) ** r * (1 + z + r * z / 2) ** (-m - 1) for r in range(n + 1)
    )


def test_zero_at_y0_and_slope():
    for z in (0.0, 0.25, 1.0):
        for m in range(4):
            assert float(jc.F0m(0.0, z, m)) == 0.0 and float(jc.F1m(0.0, z, m)) == 0.0
            # dF0m/dy near y = 0, from both sides: -J_{m,2} + 6 y J_{m,4} + O(y^2)
            for y in (0.0, 1e-12, -1e-12):
                d = float(jax.grad(jc.F0m)(y, z, m))
                want = -J(m, 2, z) + 6 * y * J(m, 4, z)
                assert abs(d - want) < 1e-12 * J(m, 2, z), (z, m, y, d)


def test_small_y_series():
    """docs/theory.md §4.3: F_{0,m} ~ sum_k (-y)^k (2k-1)!! J_{m,2k} (y = 1e-4, z = 0.5: 11 terms)."""
    y, z = 1e-4, 0.5
    for m in (0, 2):
        s0 = sum((-y) ** k * mpmath.fac2(2 * k - 1) * J(m, 2 * k, z) for k in range(1, 12))
        s1 = sum((-y) ** k * mpmath.fac2(2 * k + 1) * J(m, 2 * k, z) for k in range(1, 12))
        assert abs(float(jc.F0m(y, z, m)) - float(s0)) < 1e-12 * abs(float(s0))
        assert abs(float(jc.F1m(y, z, m)) - float(s1)) < 1e-12 * abs(float(s1))


@pytest.mark.parametrize("y,z", [(0.3, 0.25), (-0.03, 0.25), (5.0, 0.0), (1e-6, 1.0)])
def test_F1_is_one_plus_2y_dy_F0(y, z):
    for m in range(4):
        dF = float(jax.grad(jc.F0m)(y, z, m))
        lhs = float(jc.F1m(y, z, m))
        rhs = float(jc.F0m(y, z, m)) + 2 * y * dF
        assert abs(lhs - rhs) < 1e-11 * max(abs(lhs), 1e-3)


@pytest.mark.parametrize("y", [0.01, 0.2, 3.0, -0.05])
def test_elastic_recurrence(y):
    for m in range(4):
        lhs = float(jc.F1m(y, 0.0, m))
        rhs = float(jc.F0m(y, 0.0, m + 1)) - m * float(jc.F0m(y, 0.0, m))
        assert abs(lhs - rhs) < 1e-11 * max(1.0, abs(lhs))


def test_brey_santos_dufty():
    """docs/theory.md §4.4: 1 + F_{0,2}(y,0) - F_{0,1}(y,0) = F_0^BSD(y)."""
    bsd = ref.CHECKS["bsd"]
    for y, v in zip(bsd["gamma"], bsd["F0_BSD"]):
        got = 1 + float(jc.F0m(y, 0.0, 2)) - float(jc.F0m(y, 0.0, 1))
        assert abs(got - v) < 2e-13, (y, got, v)


def test_sign_and_monotonicity():
    ys = jnp.geomspace(1e-6, 100.0, 40)
    for z in (0.0, 0.5):
        for m in range(3):
            F = np.asarray(jc.F0m(ys, z, m))
            assert np.all(F < 0)
            assert np.all(np.diff(F) < 0)


def test_heat_flux_integrals_at_zero_closed_forms():
    """docs/theory.md §5.5."""
    for z in (0.0, 0.25, 0.8):
        for a in (0.0, 0.7, 2.0):
            Qy, Qx = heat_flux_integrals(0.0, z, a)  # a NamedTuple (Qy, Qx)
            if z == 0:
                qy, qx = 5 + 18 * a**2, 14 + 72 * a**2
            else:
                c, d = 1 + 1.5 * z, 1 + 2 * z
                qy = 5 / (c * d) + 12 * a**2 / z * (c**-3 - d**-3)
                qx = 14 / z * (c**-2 - d**-2) + 36 * a**2 / z * (c**-4 - d**-4)
            assert abs(float(Qy) - qy) < 1e-13 * qy and abs(float(Qx) - qx) < 1e-13 * qx


# ---------------------------------------------------------------- gradients and transforms
F0m_2 = jax.jit(lambda y, z: jc.F0m(y, z, 2))
F1m_2 = jax.jit(lambda y, z: jc.F1m(y, z, 2))


@pytest.mark.parametrize("y,z", [(0.2, 0.25), (-0.02, 0.25), (0.0, 0.25), (0.5, 0.0), (1e3, 0.05), (1e-12, 0.3)])
def test_check_grads_F0m_F1m(y, z):
    # jitted: each transform check_grads builds is one compiled program, shared by all six cases
    # (eager tracing compiled every primitive of the quadrature separately: ~50 s for the first case)
    # second order forward, first order reverse (reverse-over-reverse: the slow test below)
    for f in (F0m_2, F1m_2):
        check_grads(f, (y, z), order=2, modes=("fwd",), atol=1e-6, rtol=1e-5, eps=1e-6)
        check_grads(f, (y, z), order=1, modes=("rev",), atol=1e-6, rtol=1e-5, eps=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("y,z", [(0.2, 0.25), (-0.02, 0.25), (0.0, 0.25), (1e3, 0.05)])
def test_check_grads_F0m_F1m_second_order_reverse(y, z):
    for f in (F0m_2, F1m_2):
        check_grads(f, (y, z), order=2, modes=("rev",), atol=1e-6, rtol=1e-5, eps=1e-6)


@jax.jit
def _third_and_mixed(y, z):
    f = lambda yy, zz: jc.F0m(yy, zz, 1)  # noqa: E731
    return jax.grad(jax.grad(jax.grad(f)))(y, z), jax.grad(jax.grad(f, 1), 1)(y, z), jax.grad(jax.grad(f), 1)(y, z)


def test_higher_order_gradients_finite():
    for y in (0.0, 1e-12, -1e-12, 1e3, -0.05):
        for z in (0.0, 0.25):
            d3y, d2z, dyz = _third_and_mixed(y, z)
            assert np.isfinite(d3y) and np.isfinite(d2z) and np.isfinite(dyz)


def test_derivative_continuous_across_zero():
    g = jax.grad(jax.grad(lambda y: jc.F0m(y, 0.25, 0)))
    assert abs(float(g(1e-9)) - float(g(-1e-9))) < 1e-6 * abs(float(g(0.0)))


def test_jit_vmap_broadcast_agree():
    y = jnp.array([-0.03, 0.0, 0.1, 2.0])
    z = jnp.array([0.25, 0.5, 0.0, 1.0])
    plain = np.array([float(jc.F0m(a, b, 3)) for a, b in zip(y, z)])
    np.testing.assert_allclose(jc.F0m(y, z, 3), plain, rtol=1e-15)
    np.testing.assert_allclose(jax.jit(jc.F0m, static_argnums=2)(y, z, 3), plain, rtol=1e-14)
    np.testing.assert_allclose(jax.vmap(jc.F0m, (0, 0, None))(y, z, 3), plain, rtol=1e-14)
    assert jc.F1m(y[:, None], z[None, :], 1).shape == (4, 4)
    F0, F1 = f_moments(y, z, (0, 3), (1,))
    np.testing.assert_allclose(F0[:, 1], plain, rtol=1e-14)


def test_rules_and_levels():
    """Each level meets its documented accuracy at a generic y > 0 point (mpmath), and a larger
    node count is not worse than the default (a rule with too few nodes fails here)."""
    ref_v = mpF(0, 2, 1.0, 0.25)
    bound = {"fast": 2e-9, "default": 1e-13, "precise": 1e-13}  # README table: y > 0 errors
    for lvl, tol in bound.items():
        v = float(jc.F0m(1.0, 0.25, 2, rule=lvl))
        assert abs(v - ref_v) <= tol * abs(ref_v), (lvl, v, ref_v)
    assert abs(float(jc.F0m(1.0, 0.25, 2, rule=200)) - ref_v) < 1e-15 * abs(ref_v) * 4
    # the y < 0 rows need the default rule: "fast" misses 1e-9 there (2.5e-5 in the README table),
    # and Gauss-Laguerre, which converges only algebraically (docs/theory.md §8.2), misses 1e-6 at 128 nodes
    gl_ref = mpF(0, 2, -0.05, 0.0)
    gl = abs(float(jc.F0m(-0.05, 0.0, 2, rule=jc.GaussLaguerre(128))) - gl_ref) / abs(gl_ref)
    assert 1e-6 < gl < 1e-3, gl  # measured 5.2e-6
    assert abs(float(jc.F0m(-0.05, 0.0, 2)) - gl_ref) < 1e-12 * abs(gl_ref)
    r_neg = mpF(0, 0, -0.05, 0.25)
    assert abs(float(jc.F0m(-0.05, 0.25, 0, rule="fast")) - r_neg) > 1e-9 * abs(r_neg)
    assert abs(float(jc.F0m(-0.05, 0.25, 0)) - r_neg) < 1e-12 * abs(r_neg)


# ---------------------------------------------------------------- bad input
def test_bad_input():
    with pytest.raises(ValueError, match="m must lie"):
        jc.F0m(0.1, 0.2, -1)
    with pytest.raises(ValueError, match="m must be an integer"):
        jc.F0m(0.1, 0.2, 1.5)
    with pytest.raises(ValueError, match="z must lie"):
        jc.F0m(0.1, -1.5, 0)
    with pytest.raises(ValueError, match="y must be finite"):
        jc.F0m(float("nan"), 0.2, 0)
    with pytest.raises(ValueError, match="rule"):
        jc.F0m(0.1, 0.2, 0, rule="exact")
    with pytest.raises(jc.PrecisionError, match="float64"):
        jc.F0m(jnp.float32(0.1), 0.2, 0)
    # under jit: NaN propagates, no error
    assert np.isnan(jax.jit(lambda y: jc.F0m(y, 0.25, 1))(jnp.nan))
    # the heat-flux integrals are checked like F0m (their w-integrals need 1 + 3z/2 > 0)
    with pytest.raises(ValueError, match="z must lie in"):
        heat_flux_integrals(0.1, -0.7, 1.0)
    with pytest.raises(ValueError, match="y must be finite"):
        heat_flux_integrals(float("inf"), 0.2, 1.0)
    with pytest.raises(ValueError, match="a must be a real number"):
        heat_flux_integrals(0.1, 0.2, "1.0")
    with pytest.raises(ValueError, match="y must be a real number"):
        jc.F0m("0.1", 0.2, 0)


@pytest.mark.parametrize("n", [128, 192, 256, 320])
def test_log_trapezoid_no_scale_error(n):
    """Regression: the trapezoid step was computed as u[1] - u[0] from rounded nodes, a relative
    error ~1e-14 that scaled every integral alike (1.2e-14 at 256 nodes, growing with n).
    At a generic y > 0 point every node count must now agree with 30-digit mpmath to a few ulp."""
    r = mpF(0, 4, 1.0, 0.5)
    v = float(jc.F0m(1.0, 0.5, 4, rule=jc.LogTrapezoid(n)))
    assert abs(v - r) <= 1e-15 * abs(r), abs(v - r) / abs(r)


@pytest.mark.parametrize("y", [0.006, 0.01, 0.015])
def test_F1m_small_y_just_above_the_old_series_switch(y):
    """F₁,ₘ at small y > 0 (most nodes at 0.005 ≲ ψ ≲ 0.1): formerly Φ₂ − 1 = 2t(1 − A) − 1 cancelled
    there (2e-14..8e-14 relative, regression); now Φ₂ − 1 = −ψB₂ from the rational B₂ (no
    cancellation). Measured after: ≤ 1.0e-15 for y ∈ [0.003, 0.1], z ∈ {0, 0.25}, m ∈ {0, 2};
    tolerance 3e-15 (before: 3e-14..7e-14 at these points, so the test fails on the old forms)."""
    for m in (0, 2):
        want = mpref.F_float_mp(1, m, y, 0.25)
        got = float(jc.F1m(y, 0.25, m))
        assert abs(got / want - 1) <= 3e-15, (y, m, got, want)
