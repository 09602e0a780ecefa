"""jaxcouette.special: Gaussian averages A, Φ₂, Ψ₂, Ψ₄, erfcx, the σ kernel.

References: 60-digit mpmath closed forms (tests/references/reference.py, averages_mp); tolerances are those of
the recipe (docs/theory.md §8.1) as measured, stated per test.
"""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import reference as ref
from jaxcouette.special import PSI_SWITCH, erfcx, gaussian_averages, sigma_kernel

NAMES = ("A", "Phi2", "Psi2", "Psi4")

# one compiled program: values and first derivatives of the four averages at a vector of ψ
_averages_and_grads = jax.jit(jax.vmap(lambda psi: jnp.stack(
    [jnp.stack(jax.value_and_grad(lambda p, i=i: gaussian_averages(p, NAMES)[i])(psi)) for i in range(4)])))

PSIS = [-50.0, -1.0, -0.0101, -0.00999, -1e-5, 0.0, 1e-5, 7.044e-4, 7.07e-4, 7.097e-4, 0.00999, 0.0101, 0.5,
        100.0, 1e6]


def test_gaussian_averages_vs_mpmath():
    got = np.asarray(_averages_and_grads(jnp.asarray(PSIS)))[:, :, 0]
    # tolerances of the recipe (docs/theory.md §8.1): closed forms lose k digits per order near the switch
    # (A's 1-3 ulp error times 1/ψ ≈ 100 in Φ₂ just above it; measured maxima on 300 ψ in
    # [0.01, 10]: 5.9e-16, 1.9e-14, 1.2e-12, 3.5e-11)
    for psi, row in zip(PSIS, got):
        want = ref.averages_mp(psi)
        for g, w, tol, name in zip(row, want, (1e-15, 3e-14, 2e-12, 5e-11), NAMES):
            assert abs(g - w) <= tol * abs(w), (psi, name, g, w)


def test_erfcx_zero_band_avoided():
    """jax.scipy's erfcx returns 0 for x in [26.54, 26.64] (ψ ≈ 7.07e-4): the series branch is used,
    so A and its derivative follow the series there (A ≈ 1 − ψ, A' ≈ −1)."""
    psi = jnp.linspace(7.0e-4, 7.15e-4, 41)
    (A,) = gaussian_averages(psi, ("A",))
    # A = 1 - psi + 3 psi^2 - ...: the next term is 3 psi^2 <= 1.6e-6
    assert np.all(np.abs(np.asarray(A) - (1 - np.asarray(psi))) < 2e-6)
    dA = jax.vmap(jax.grad(lambda p: gaussian_averages(p, ("A",))[0]))(psi)
    assert np.allclose(dA, -1.0, atol=1e-2)  # -Ψ₂ ≈ -1 + 6ψ, not the -2/√π slope of a zeroed erfcx


def test_erfcx_cody_vs_mpmath():
    """erfcx used by A(ψ > 0) (Cody's rational forms, all three regions and their joins), to 8e-16
    (measured max 4.9e-16 on (0, 7.5]); NaN for x < 0."""
    import mpmath as mp

    xs = np.concatenate([np.geomspace(1e-8, 0.46875, 40), np.linspace(0.46875, 4.0, 60),
                         np.linspace(4.0, 7.5, 40), [np.nextafter(0.46875, 1.0), np.nextafter(4.0, 5.0), 0.0]])
    with mp.workdps(40):
        ref_v = np.array([float(mp.erfc(mp.mpf(x)) * mp.exp(mp.mpf(x) ** 2)) for x in xs])
    v = np.asarray(jax.jit(erfcx)(jnp.asarray(xs)))
    np.testing.assert_allclose(v, ref_v, rtol=8e-16)
    assert np.isnan(float(erfcx(-1.0)))


def test_sigma_kernel_elastic_limit_and_gradient():
    w = jnp.array([0.0, 1e-3, 1.0, 30.0])
    np.testing.assert_allclose(sigma_kernel(w, 0.0), w, rtol=0, atol=0)
    # d sigma/dz at z = 0 is -w^2/4
    g = jax.vmap(jax.grad(sigma_kernel, argnums=1), (0, None))(w, 0.0)
    np.testing.assert_allclose(g, -np.asarray(w) ** 2 / 4, rtol=1e-12)
    np.testing.assert_allclose(sigma_kernel(2.0, 1e-5), 2 / 1e-5 * (-math.expm1(-1e-5)), rtol=1e-15)


def test_sigma_kernel_continuous_at_switch():
    """σ(w, z) = w E(zw/2): series for |zw/2| < 1e-4; value and d/dz match across the switch."""
    w = 2.0
    f = jax.jit(jax.vmap(jax.value_and_grad(lambda z: sigma_kernel(w, z))))
    for x in (1e-4, -1e-4):
        zb, za = 2 * x / w * (1 - 1e-12), 2 * x / w * (1 + 1e-12)
        (vb, va), (db, da) = (np.asarray(t) for t in f(jnp.array([zb, za])))
        assert abs(va - vb) <= 1e-14 * abs(vb)
        assert abs(da - db) <= 1e-10 * abs(db), (x, da, db)
        assert abs(db - (-(w**2) / 4) * (1 - zb * w / 3)) <= 1e-8 * abs(db)  # dσ/dz = -w²/4 + ...


# Tolerances (about 3x the jumps measured with jax 0.10.2): the closed forms just above the switch carry
# the errors of docs/theory.md §8.1; values jump by A 2e-15, Phi2 2e-14, Psi2 9e-13, Psi4 3.6e-11 (relative).
# Their derivatives lose more digits (one order higher in the cancellation of the closed form):
# measured derivative jumps A' 1.6e-12, Phi2' 5.8e-11, Psi2' 1.5e-9, Psi4' 3.4e-8 (at psi = +0.01; the
# Dawson side psi = -0.01 is ~10x better).
VAL_TOL = {"A": 1e-10, "Phi2": 1e-10, "Psi2": 1e-10, "Psi4": 2e-10}
DER_TOL = {"A": 1e-10, "Phi2": 2e-10, "Psi2": 5e-9, "Psi4": 1e-7}


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_gaussian_averages_continuous_at_switch(sign):
    s = sign * PSI_SWITCH
    eps = 1e-13
    psi = jnp.array([s * (1 - eps), s * (1 + eps), s * (1 - 1e-6), s * (1 + 1e-6)])
    out = np.asarray(_averages_and_grads(psi))  # (4 psi, 4 names, 2)
    for i, name in enumerate(NAMES):
        below, above = out[0, i], out[1, i]
        assert abs(above[0] - below[0]) <= VAL_TOL[name] * abs(below[0]), (name, below, above)
        assert abs(above[1] - below[1]) <= DER_TOL[name] * abs(below[1]), (name, below, above)
        # Taylor continuation over 2e-6 |psi_s| from the series side predicts the closed-form side
        pred = out[2, i, 0] + out[2, i, 1] * (float(psi[3]) - float(psi[2]))
        assert abs(out[3, i, 0] - pred) <= VAL_TOL[name] * abs(pred) + 1e-14, name
    # derivative identities hold on both sides: A' = -Psi2, Phi2' = -Psi4
    for j in (0, 1):
        assert abs(out[j, 0, 1] + out[j, 2, 0]) <= 1e-10 * out[j, 2, 0]
        assert abs(out[j, 1, 1] + out[j, 3, 0]) <= 1e-9 * out[j, 3, 0]


def test_gaussian_averages_finite_everywhere():
    psi = jnp.concatenate([-jnp.logspace(-300, 3, 200), jnp.array([0.0]), jnp.logspace(-300, 6, 200)])
    out = np.asarray(_averages_and_grads(psi))
    assert np.all(np.isfinite(out))
    assert np.allclose(out[200, :, 0], [1.0, 1.0, 1.0, 3.0], rtol=0, atol=0)


def test_averages_signs_and_monotonicity():
    """docs/theory.md §4.1: 0 < A, Φ₂ < 1 and Ψ₂, Ψ₄ > 0 for ψ > 0; A, Φ₂ decreasing."""
    psi = jnp.logspace(-6, 4, 64)
    out = np.asarray(_averages_and_grads(psi))
    A, P2, S2, S4 = out[:, 0, 0], out[:, 1, 0], out[:, 2, 0], out[:, 3, 0]
    assert np.all((A > 0) & (A < 1) & (P2 > 0) & (P2 < 1) & (S2 > 0) & (S4 > 0))
    assert np.all(np.diff(A) < 0) and np.all(np.diff(P2) < 0)
