"""Tests of the DSMC simulator (jaxcouette.dsmc).

Reference numbers are hard-coded from THEORY.md (the package never reads the spec at run time):

* §5.3 / §9.6, "gk", α = 0.5 (z = 0.25): uniform shear flow a_th = 0.765465545, P_yy/p = 0.8,
  N = 0.6, η* = 0.64, M = 0;
* §9.5, run B2 ("gk", α = α12 = 0.5, ω = 1, μ = 2, L = 8, U_w = 20 in simulation units): theory at
  the measured a = 1.0614: γ = 0.0637, η* = 0.491, N = 0.801, M = 0.051, P_yy/p = 0.716,
  κ* = 0.560, φ* = 1.03, χ = 1.631, η1* = 0.526, N1 = 0.975.
"""
import math
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxcouette import dsmc

ENGINE = sys.modules["jaxcouette.dsmc.simulate"]

A_TH = 0.765465545  # THEORY.md §10.2, gk alpha = 0.5
USF_REF = {"a": A_TH, "Pyy": 0.8, "N": 0.6, "eta": 0.64}  # §5.3
B2_THEORY = {"gamma": 0.0637, "eta": 0.491, "N": 0.801, "M": 0.051, "Pyy": 0.716, "kappa": 0.560,
             "phi": 1.03, "chi": 1.631, "eta1": 0.526, "N1": 0.975}  # §9.5, theory at a = 1.0614


def tiny_scene(**kw):
    args = dict(alpha=0.5, wall_speed=4.0, length=8.0, particles=4000, cells=20, mass_ratio=2.0)
    args.update(kw)
    return dsmc.couette_scene(**args)


# ------------------------------------------------------------------------------------------ input
@pytest.mark.parametrize(
    "kw, name",
    [
        (dict(alpha=0.0), "alpha"),
        (dict(alpha=1.5), "alpha"),
        (dict(particles=-5), "particles"),
        (dict(length=-1.0), "length"),
        (dict(wall_temperature=0.0), "wall_temperature"),
        (dict(mass_ratio=-1.0), "mass_ratio"),
        (dict(alpha12=2.0), "alpha12"),
        (dict(cells=0), "cells"),
        (dict(dt=0.0), "dt"),
        (dict(model="nope"), "model"),
    ],
)
def test_bad_scene_raises(kw, name):
    with pytest.raises(ValueError, match=name):
        tiny_scene(**kw)


def test_bad_run_arguments_raise():
    sc = tiny_scene()
    with pytest.raises(ValueError, match="steps"):
        dsmc.simulate(sc, key=0, steps=-1)
    with pytest.raises(ValueError, match="transient"):
        dsmc.simulate(sc, key=0, steps=10, transient=10)
    with pytest.raises(ValueError, match="blocks"):
        dsmc.simulate(sc, key=0, steps=10, blocks=0)
    with pytest.raises(ValueError, match="sample"):
        dsmc.Scene(boundary=dsmc.Walls(8.0, 1.0), gas=dsmc.Gas(100, 0.5), sample=("foo",))
    with pytest.raises(ValueError, match="alpha"):
        dsmc.run_couette(alpha=-0.1, wall_speed=1.0)
    with pytest.raises(ValueError, match="particles"):
        dsmc.run_couette(alpha=0.5, wall_speed=1.0, particles=0)


# ---------------------------------------------------------------- the scene pays only for its physics
def _eqn_count(scene):
    st = dsmc.init_state(scene, 0)
    tabs = ENGINE._gen_tables(ENGINE._initial_budgets(scene), st.key, st.step, st.gas.v.dtype)
    jaxpr = jax.make_jaxpr(lambda s, t: ENGINE._step(scene, t, s, True))(st, tabs)

    def count(j):
        n = 0
        for e in j.eqns:
            n += 1
            for p in e.params.values():
                for q in (p if isinstance(p, (tuple, list)) else (p,)):
                    if hasattr(q, "jaxpr") and hasattr(q.jaxpr, "eqns"):  # ClosedJaxpr
                        n += count(q.jaxpr)
                    elif hasattr(q, "eqns"):  # Jaxpr
                        n += count(q)
        return n

    return count(jaxpr.jaxpr)


def test_scene_only_pays_for_declared_physics():
    full = tiny_scene()
    no_imp = tiny_scene(mass_ratio=None)
    elastic = tiny_scene(mass_ratio=None, alpha=1.0)
    few = tiny_scene(mass_ratio=None, sample=("density", "velocity"))
    assert dsmc.init_state(no_imp, 0).impurity is None
    assert not elastic.has_gas_drag and no_imp.has_gas_drag
    assert not tiny_scene(alpha=1.0, alpha12=1.0).has_impurity_drag
    assert len(few.sample_columns) == 4 and len(full.sample_columns) == 13
    n_full, n_noimp, n_el, n_few = map(_eqn_count, (full, no_imp, elastic, few))
    assert n_full > 1.5 * n_noimp
    assert n_el < n_noimp
    assert n_few < n_noimp


# ------------------------------------------------------------------------ reproducibility and I/O
def test_same_key_bit_identical_and_save_load(tmp_path):
    sc = tiny_scene()
    r1 = dsmc.simulate(sc, key=7, steps=60, transient=20, blocks=2)
    r2 = dsmc.simulate(sc, key=jax.random.key(7), steps=60, transient=20, blocks=2)
    r3 = dsmc.simulate(sc, key=8, steps=60, transient=20, blocks=2)
    for sp in ("gas", "impurity"):
        np.testing.assert_array_equal(r1.sums[sp], r2.sums[sp])
        assert not np.array_equal(r1.sums[sp], r3.sums[sp])
    np.testing.assert_array_equal(np.asarray(r1.state.gas.v), np.asarray(r2.state.gas.v))
    path = tmp_path / "run.npz"
    r1.save(path)
    back = dsmc.load_result(path)
    assert back.scene == sc
    np.testing.assert_array_equal(back.sums["gas"], r1.sums["gas"])
    assert back.metadata()["versions"]["jax"] == jax.__version__
    m1, m2 = dsmc.measure(r1), dsmc.measure(back)
    assert m1["a"] == m2["a"]


def test_split_run_equals_single_run():
    """Random numbers depend only on (key, step): chunking does not change the trajectory."""
    sc = tiny_scene(mass_ratio=None)
    a = dsmc.simulate(sc, key=3, steps=40, transient=20, blocks=1, chunk_steps=7)
    b = dsmc.simulate(sc, key=3, steps=40, transient=20, blocks=1, chunk_steps=1000)
    np.testing.assert_array_equal(a.sums["gas"], b.sums["gas"])


# ------------------------------------------------------------------------------- physics units
def test_equilibrium_at_rest():
    """Still walls, elastic gas: uniform density, T = T_w, no flow, isotropic pressure.

    The BGK step conserves energy only on average, so the total energy random-walks and is pulled
    back only by the walls: cell temperatures fluctuate by a few per cent on short runs."""
    sc = dsmc.couette_scene(alpha=1.0, wall_speed=0.0, length=6.0, particles=20000, cells=10,
                            wall_temperature=2.0, mass_ratio=3.0)
    r = dsmc.simulate(sc, key=1, steps=600, transient=100, blocks=5)
    g = dsmc.profiles(r, "gas")
    i = dsmc.profiles(r, "impurity")
    np.testing.assert_allclose(g["n"], 1.0, atol=0.03)
    np.testing.assert_allclose(g["T"], 2.0, rtol=0.06)
    assert abs(np.mean(g["T"]) / 2.0 - 1) < 0.03
    np.testing.assert_allclose(i["T"], 2.0, rtol=0.08)
    np.testing.assert_allclose(g["u"], 0.0, atol=0.12)
    for k in range(3):
        np.testing.assert_allclose(g["P"][:, k, k], 2.0, rtol=0.08)
    np.testing.assert_allclose(g["q"], 0.0, atol=0.1)


def test_relaxation_conserves_on_average_and_drag_cools():
    """One collision stage in a homogeneous box: momentum and energy are conserved on average by
    the BGK step (no fix-up), and the drag multiplies the peculiar energy by exp(-zeta dt)."""
    N = 200_000
    sc = dsmc.usf_scene(alpha=1.0, shear_rate=0.0, particles=N, dt=0.05)
    st = dsmc.init_state(sc, 0)
    # an anisotropic state: stretch v_x
    st = st._replace(gas=st.gas._replace(v=st.gas.v * jnp.array([1.5, 1.0, 0.7])))
    tabs = ENGINE._gen_tables((N, 1, 1, 1), st.key, st.step, st.gas.v.dtype)
    new, _, cnt = ENGINE._step(sc, tabs, st, False)
    v0, v1 = np.asarray(st.gas.v), np.asarray(new.gas.v)
    assert 0.03 * N < cnt[0] < 0.07 * N  # 1 - exp(-nu dt) with nu = T^(1/2) ~ 1.07
    np.testing.assert_allclose(np.sum(v1 ** 2), np.sum(v0 ** 2), rtol=1e-12)  # LE box: exact
    # anisotropy relaxes by the fraction replaced
    assert np.var(v1[:, 0]) < np.var(v0[:, 0])
    # cell-level (walls) version: conservation only on average
    scw = dsmc.couette_scene(alpha=0.5, wall_speed=0.0, length=1e6, particles=N, cells=1, dt=0.05)
    st = dsmc.init_state(scw, 0)
    st = st._replace(gas=st.gas._replace(y=st.gas.y * 0.0))
    tabs = ENGINE._gen_tables((N, 1, 1, 1), st.key, st.step, st.gas.v.dtype)
    new, _, cnt = ENGINE._step(scw, tabs, st, False)
    # undo the streaming (no wall is reached: length is huge); velocities are post-collision
    v0, v1 = np.asarray(st.gas.v), np.asarray(new.gas.v)
    T0 = np.mean(np.sum((v0 - v0.mean(0)) ** 2, 1)) / 3
    nu = 1e6 / N / (1e6) * N * math.sqrt(T0)  # density 1 in the single cell
    zeta = 0.25 * nu
    E0 = np.sum((v0 - v0.mean(0)) ** 2)
    E1 = np.sum((v1 - v1.mean(0)) ** 2)
    assert abs(E1 / E0 - math.exp(-zeta * 0.05)) < 3 * math.sqrt(2 / (3 * N)) * 0.3 + 1e-3
    np.testing.assert_allclose(v1.mean(0), v0.mean(0), atol=3 * math.sqrt(0.3 * T0 / N))


def test_run_couette_units():
    """length is in wall mean free paths (L_sim = length·√2); dt in 1/nu_w; only U_w/T_w^½ matters:
    scaling T_w by 4 and U_w by 2 gives the same reduced results (exactly: powers of two)."""
    kw = dict(alpha=0.5, length=5.0, particles=3000, steps=300, cells=20, blocks=3, key=2)
    r1 = dsmc.run_couette(wall_speed=4.0, wall_temperature=1.0, **kw)
    r4 = dsmc.run_couette(wall_speed=8.0, wall_temperature=4.0, **kw)
    assert r1["L_sim"] == pytest.approx(5.0 * math.sqrt(2.0))
    assert r1["dt_sim"] == pytest.approx(0.01) and r4["dt_sim"] == pytest.approx(0.005)
    for k in ("a", "gamma", "eta", "N", "M", "Pyy"):
        assert r4[k] == pytest.approx(r1[k], rel=1e-9, abs=1e-12), k
    assert set(["a_err", "gamma_err", "eta_err", "N_err", "M_err", "kappa_err", "phi_err"]) <= set(r1)
    assert "chi" not in r1
    assert dsmc.MEAN_FREE_PATH == pytest.approx(math.sqrt(2.0))


def test_lees_edwards_usf_reproduces_threshold_rheology():
    """Homogeneous Lees–Edwards USF, gk, alpha = 0.5: a_th and the USF rheology within 2 %
    (THEORY.md §5.3, §9.6)."""
    r = dsmc.run_usf(alpha=0.5, particles=20_000, steps=3000, dt=0.02, key=11, blocks=10)
    for k, ref in USF_REF.items():
        assert abs(r[k] / ref - 1) < 0.02, (k, r[k], ref)
    assert abs(r["M"]) < 0.01


# --------------------------------------------------------------------------------- slow validation
@pytest.mark.slow
def test_usf_relaxes_to_threshold_from_a_sheared_start():
    """Starting at a = 1.0 (hotter steady state), T evolves until a -> a_th."""
    r = dsmc.run_usf(alpha=0.5, shear_rate=1.0, particles=20_000, steps=8000, transient=4000,
                     dt=0.02, key=5)
    assert abs(r["a"] / A_TH - 1) < 0.01
    assert abs(r["N"] / 0.6 - 1) < 0.02


@pytest.mark.slow
def test_couette_b2_agrees_with_theory():
    """Couette, gk, alpha = alpha12 = 0.5, mu = 2, L = 8, U_w = 20 (run B2 of THEORY.md §9.5) at
    reduced size: gamma, eta*, N, chi agree with theory within 3 % (or 3 sigma)."""
    r = dsmc.run_couette(alpha=0.5, wall_speed=20.0, length=8.0 / math.sqrt(2.0), particles=20_000,
                         steps=10_000, mass_ratio=2.0, key=3)
    # the measured a should be near B2's 1.0614; the theory values are at that a
    assert abs(r["a"] - 1.0614) < 0.015
    # correct the reference to the measured a with the local slopes of the theory (§10.3/§10.5)
    da = r["a"] - 1.0614
    slopes = {"gamma": 0.33, "eta": -0.37, "N": 0.62, "chi": 0.19}  # d(quantity)/da near a = 1.06
    for k in ("gamma", "eta", "N", "chi"):
        ref = B2_THEORY[k] + slopes[k] * da
        tol = max(0.03 * abs(ref), 3 * r[k + "_err"])
        assert abs(r[k] - ref) < tol, (k, r[k], ref, r[k + "_err"])
    for k in ("M", "Pyy", "kappa", "phi", "eta1", "N1"):
        assert abs(r[k] / B2_THEORY[k] - 1) < 0.1, (k, r[k])
    assert r["p_spread"] < 0.03
