"""Per-wall temperatures and velocities of the Couette DSMC (the agreed wall API: ``wall_speed``,
``wall_temperature`` and the overrides ``wall_velocity_lower/upper``, ``wall_temperature_lower/upper``).

References (no package code): a diffuse wall at temperature T_w moving at u_w re-emits the
flux-weighted Maxwellian (⟨v_x⟩ = u_w, var v_x = var v_z = T_w/m, ⟨v_y²⟩ = 2T_w/m away from the wall);
between elastic walls at rest at different temperatures the steady state conducts heat with the
exact balance laws ∂_y q_y = 0 and ∂_y P_yy = 0 (no flow, no viscous heating), Fourier's law with
the kinetic model's κ* = 1 (its Navier–Stokes value, the theory's κ* at a = 0, α = 1); moving both
walls by V is a Galilean shift (every reduced quantity the same, u_x shifted by V). The bit-identity
of symmetric walls with the code before the per-wall fields: ``benchmarks/dsmc_same_bits.py``. Each
wall's own flux Maxwellian and the Galilean shift at the fixture size: ``tests/test_dsmc.py`` (they
share its compiled programs).
"""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxcouette import dsmc
from jaxcouette.dsmc.params import Params, make_params


def test_wall_keywords_and_their_rules():
    base = dict(alpha=0.5, length=8.0, particles=400, cells=10)
    _, p = dsmc.couette(wall_speed=4.0, wall_temperature=2.0, **base)
    assert (float(p.wall_velocity_lower), float(p.wall_velocity_upper)) == (-2.0, 2.0)
    assert float(p.wall_speed) == 4.0 and float(p.wall_temperature) == 2.0
    # the same walls spelled per wall are the same params, bit for bit
    _, q = dsmc.couette(wall_velocity_lower=-2.0, wall_velocity_upper=2.0, wall_temperature_lower=2.0,
                        wall_temperature_upper=2.0, **base)
    assert all(np.array_equal(a, b) for a, b in zip(p, q))
    # both velocities: wall_speed optional; if given it must be upper - lower (to rounding)
    _, r = dsmc.couette(wall_velocity_lower=0.1, wall_velocity_upper=0.4, **base)
    assert float(r.wall_speed) == pytest.approx(0.3)
    dsmc.couette(wall_velocity_lower=0.1, wall_velocity_upper=0.4, wall_speed=0.3, **base)
    with pytest.raises(ValueError, match=r"wall_speed = 3.0 contradicts wall_velocity_upper - wall_velocity_lower "
                                         r"= 2.0 - 0.0 = 2.0"):
        dsmc.couette(wall_speed=3.0, wall_velocity_lower=0.0, wall_velocity_upper=2.0, **base)
    with pytest.raises(ValueError, match="wall_speed = 4.0 contradicts"):  # the default upper wall is +U/2
        dsmc.couette(wall_speed=4.0, wall_velocity_lower=0.0, **base)
    with pytest.raises(ValueError, match="wall_speed"):
        dsmc.couette(**base)
    with pytest.raises(ValueError, match="wall_speed"):
        dsmc.couette(wall_velocity_upper=1.0, **base)
    for k in ("wall_temperature_lower", "wall_temperature_upper"):
        for bad in (0.0, -1.0, [1.0, 0.0]):
            with pytest.raises(ValueError, match=k):
                dsmc.couette(wall_speed=1.0, **{k: bad}, **base)
    # sequences are ensemble members; the mean wall temperature is a derived (read-only) value
    _, e = dsmc.couette(wall_speed=1.0, wall_temperature_upper=[1.0, 3.0], **base)
    assert e.ensemble_shape == (2,) and np.array_equal(e.wall_temperature, [1.0, 2.0])
    with pytest.raises(ValueError, match="ensemble"):
        dsmc.couette(wall_speed=1.0, wall_temperature_upper=[1.0, 3.0], wall_velocity_lower=[0.0, 1.0, 2.0],
                     wall_velocity_upper=[1.0, 2.0, 3.0], **base)
    # per-wall params survive the files' dict round trip; the older layout reads as symmetric walls
    _, w = dsmc.couette(wall_velocity_lower=[0.0, 1.0], wall_velocity_upper=2.0, wall_temperature_lower=0.5,
                        wall_temperature_upper=[2.0, 3.0], **base)
    assert all(np.array_equal(a, b) for a, b in zip(Params.from_dict(w.to_dict()), w))
    assert np.array_equal(w.wall_speed, [2.0, 1.0]) and np.array_equal(w.wall_temperature, [1.25, 1.75])
    old = {k: v for k, v in p.to_dict().items() if not k.startswith("wall_")}
    back = Params.from_dict(dict(old, wall_speed=4.0, wall_temperature=2.0))
    assert all(np.array_equal(a, b) for a, b in zip(back, p))
    # Lees–Edwards params have walls at rest (unused)
    le = make_params(n_impurities=0, alpha=0.5, dt=0.02, length=1.0, shear_rate=1.0)
    assert float(le.wall_speed) == 0.0 and float(le.wall_temperature) == 1.0


# ------------------------------------------------------------------------------ slow validation
def _slope(one, C, field):
    """Estimator for dsmc.jackknife: the least-squares slope of a cell profile across the channel,
    relative to its mean (d ln/d(y/L)), and the mean, of member result ``one``."""
    y = (np.arange(C) + 0.5) / C - 0.5

    def est(S, nb):
        f = dsmc.cell_moments(S["gas"], one.columns, samples=one.samples_per_block * nb,
                              particles=one.scene.particles)
        out = {}
        for k, v in (("qy", f["q"][:, 1]), ("Pyy", f["P"][:, 1, 1]), ("p", f["n"] * f["T"])):
            out[k + "_slope"] = np.polyfit(y, v, 1)[0] / np.mean(v)
            out[k] = np.mean(v)
        out["T_hot_minus_cold"] = np.mean(f["T"][-C // 4:]) - np.mean(f["T"][:C // 4])
        return out

    return est


@pytest.mark.slow  # one 3-member ensemble, 6000 steps (~1 min on 2 shared cores)
def test_heat_conduction_and_galilean_shift():
    """Member 0: elastic gas (α = 1) between walls at rest at T = 1 (lower) and 2 (upper): the heat
    flux q_y < 0 (downwards) and uniform, P_yy and p = nT uniform (relative slopes across the channel
    within 4 jackknife errors; p allows 2 % more for the Burnett anisotropy P_yy − p), T rising
    towards the hot wall, and κ* = 1 (the model's Navier–Stokes value) within 4 errors + 10 % for
    the Knudsen layers inside the fitted bulk of this 5.7-mean-free-path channel. Measured (key 6):
    q_y = −0.254 ± 0.011, slopes q_y −0.21 ± 0.08, P_yy 0.002 ± 0.024, p 0.004 ± 0.021, κ* =
    0.84 ± 0.06. Members 1, 2 (α = 0.7, U_w = 4): the same run (same
    key) with both walls moved by V = 3: a, γ, η*, N, M, P_yy/p within one error of each other
    (here equal to rounding: the step is shift-invariant but for the last bits), u_x shifted by V."""
    k0, k1 = jax.random.key(6), jax.random.key(5)
    V = 3.0
    m, r = dsmc.run_couette(alpha=[1.0, 0.7, 0.7], wall_velocity_lower=[0.0, -2.0, -2.0 + V],
                            wall_velocity_upper=[0.0, 2.0, 2.0 + V], wall_temperature_lower=1.0,
                            wall_temperature_upper=[2.0, 1.0, 1.0], length=8.0, particles=4000, cells=20, dt=0.02,
                            steps=6000, transient=1000, blocks=64, key=jnp.stack([k0, k1, k1]), return_result=True)
    one = r.member(0, state=False)
    jk = dsmc.jackknife(_slope(one, 20, None), {"gas": one.sums["gas"]})
    v, e = jk.value, jk.error
    assert v["qy"] < -5 * e["qy"], (v["qy"], e["qy"])
    assert abs(v["qy_slope"]) < 4 * e["qy_slope"], (v["qy_slope"], e["qy_slope"])
    assert abs(v["Pyy_slope"]) < 4 * e["Pyy_slope"], (v["Pyy_slope"], e["Pyy_slope"])
    assert abs(v["p_slope"]) < 4 * e["p_slope"] + 0.02, (v["p_slope"], e["p_slope"])
    assert v["T_hot_minus_cold"] > 5 * e["T_hot_minus_cold"]
    T = dsmc.profiles(r, "gas", member=0)["T"]
    assert np.all((T > 1.0) & (T < 2.0)) and np.all(np.diff(T[::4]) > 0)
    assert abs(float(m.kappa[0]) - 1.0) < 4 * float(m.kappa_err[0]) + 0.1, (m.kappa[0], m.kappa_err[0])
    for k in ("a", "gamma", "eta", "N", "M", "Pyy"):
        x, err = np.asarray(getattr(m, k)), np.asarray(getattr(m, k + "_err"))
        assert abs(x[2] - x[1]) <= err[1], (k, x[1:], err[1])
    u1, u2 = (dsmc.profiles(r, "gas", member=i)["u"][:, 0] for i in (1, 2))
    np.testing.assert_allclose(u2 - u1, V, atol=1e-9)
