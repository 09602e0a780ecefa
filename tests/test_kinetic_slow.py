"""Slow tier of the kinetic solver (issue 26): implicit derivatives against finite differences,
jit/vmap agreement, the ensemble program, convergence to the bulk theory in wide channels, the centre
distribution against ``velocity_marginal``, the DSMC's cached figure data, the Couette classes with
asymmetric walls. Run with ``python -m pytest -m slow tests/test_kinetic_slow.py``."""
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcouette as jc
from jaxcouette import kinetic
from jaxcouette.couette_classes import classify_couette
from jaxcouette.kinetic.observables import bulk_observables, design_for

pytestmark = pytest.mark.slow

SMALL = kinetic.Discretisation(cells=24, vx=32, vy=12, tol=1e-13, gmres_tol=1e-12)


@pytest.fixture(scope="module")
def grad_setup():
    design, start = design_for(20.0, length=8.0, alpha=0.5, mass_ratio=2.0, discretisation=SMALL)

    def obs(alpha, alpha12, mu, U, Tw):
        o = bulk_observables(U, length=8.0, alpha=alpha, alpha12=alpha12, mass_ratio=mu, wall_temperature=Tw,
                             discretisation=SMALL, design=design, start=start)
        return jnp.stack([o.gamma[0], o.chi[0], o.eta[0]])

    return obs, (0.5, 0.6, 2.0, 20.0, 1.0)


def test_implicit_derivatives_equal_finite_differences(grad_setup):
    obs, x = grad_setup
    J = jax.jacfwd(obs, argnums=(0, 1, 2, 3, 4))(*x)  # tangent linear solves
    G = jax.grad(lambda *a: obs(*a)[0], argnums=(0, 1, 2, 3, 4))(*x)  # adjoint solve (γ)
    Gc = jax.grad(lambda *a: obs(*a)[1], argnums=(0, 1, 2, 3, 4))(*x)  # adjoint solve (χ)
    steps = (1e-5, 1e-5, 1e-5, 1e-4, 1e-5)
    for k, h in enumerate(steps):
        xp, xm = list(x), list(x)
        xp[k] += h
        xm[k] -= h
        fd = (np.asarray(obs(*xp)) - np.asarray(obs(*xm))) / (2 * h)
        scale = np.maximum(np.abs(fd), 1e-3)
        np.testing.assert_array_less(np.abs(np.asarray(J[k]) - fd) / scale, 1e-6)
        assert abs(float(G[k]) - fd[0]) / scale[0] < 1e-6
        assert abs(float(Gc[k]) - fd[1]) / scale[1] < 1e-6
    # the gas does not feel the tracer: dγ/dα12 = dγ/dμ = 0 exactly
    assert float(G[1]) == 0.0 and float(G[2]) == 0.0


def test_jit_and_vmap_agree():
    design, start = design_for([16.0, 20.0], length=8.0, alpha=0.5, mass_ratio=2.0, discretisation=SMALL)
    f = lambda U: bulk_observables(U, length=8.0, alpha=0.5, mass_ratio=2.0, discretisation=SMALL, design=design,  # noqa: E731
                                   start=start)
    both = f(jnp.array([16.0, 20.0]))
    jitted = jax.jit(f)(jnp.array([16.0, 20.0]))
    np.testing.assert_allclose(np.asarray(jitted.gamma), np.asarray(both.gamma), rtol=1e-12)
    one = bulk_observables(20.0, length=8.0, alpha=0.5, mass_ratio=2.0, discretisation=SMALL,
                           design=jax.tree_util.tree_map(lambda v: v[1:], design),
                           start=jax.tree_util.tree_map(lambda v: v[1:], start))
    assert abs(float(one.gamma[0]) / float(both.gamma[1]) - 1) < 1e-10
    assert abs(float(one.chi[0]) / float(both.chi[1]) - 1) < 1e-10


def test_ensemble_members_are_the_single_solves():
    d = kinetic.Discretisation(cells=40, vx=32, vy=20)
    ens = kinetic.solve_couette(alpha=0.5, wall_speed=[12.0, 20.0], length=[10.0, 8.0], mass_ratio=2.0,
                                discretisation=d, error_estimate=False)
    one = kinetic.solve_couette(alpha=0.5, wall_speed=12.0, length=10.0, mass_ratio=2.0, discretisation=d,
                                error_estimate=False)
    assert ens.gamma.shape == (2,) and ens.chi.shape == (2,)
    # each member has its own pilot-designed grid: the same design as the single solve
    assert abs(ens.gamma[0] / one.gamma - 1) < 1e-8 and abs(ens.chi[0] / one.chi - 1) < 1e-8
    assert ens.gamma[0] < 0.01 < ens.gamma[1]  # A2 near a_th, B2 above


def test_error_estimate_brackets_the_grid_error():
    coarse = kinetic.solve_couette(alpha=0.5, wall_speed=20.0, length=8.0, mass_ratio=2.0,
                                   discretisation=kinetic.Discretisation(cells=48, vx=32, vy=24), error_estimate=True)
    fine = kinetic.solve_couette(alpha=0.5, wall_speed=20.0, length=8.0, mass_ratio=2.0,
                                 discretisation=kinetic.Discretisation(cells=144, vx=48, vy=64, cluster=6.0),
                                 error_estimate=False)
    for k in ("gamma", "chi", "eta", "N"):
        err = abs(getattr(coarse, k) - getattr(fine, k))
        est = getattr(coarse, k + "_err")
        assert err < 4 * est + 1e-12, (k, err, est)  # an estimate of the size of the error, not a bound


def test_centre_distribution_is_the_bulk_theory():
    # a channel twice B2's width at a similar shear rate: the centre is bulk
    r = kinetic.solve_couette(alpha=0.5, wall_speed=36.0, length=16.0,
                              discretisation=kinetic.Discretisation(cells=160, vx=56, vy=48, cluster=6.0),
                              error_estimate=False)
    for comp in ("x", "y"):
        c, phi = r.marginal(0.0, component=comp)
        keep = np.abs(c) < 3.0
        th = np.asarray(jc.velocity_marginal(jnp.asarray(c[keep]), component=comp, a=float(r.a), alpha=0.5))
        err = np.max(np.abs(phi[keep] - th)) / np.max(th)
        assert err < 0.01, (comp, err)


def test_cached_dsmc_figure_states():
    from jaxcouette.figures import CACHE_FILE

    pts = json.loads(CACHE_FILE.read_text())["points"]
    runs = sorted({(p["U_w"], p["L_sim"]) for p in pts})
    U = [u for u, _ in runs]
    L = [l for _, l in runs]
    r = kinetic.solve_couette(alpha=0.5, wall_speed=U, length=L, mass_ratio=[2.0, 0.5],
                              discretisation=kinetic.Discretisation(cells=100, vx=48, vy=48, cluster=6.0),
                              error_estimate=False)
    pulls = {k: [] for k in ("a", "gamma", "eta", "N", "chi", "eta1", "N1")}
    for p in pts:
        i = runs.index((p["U_w"], p["L_sim"]))
        j = [2.0, 0.5].index(p["mu"])
        for k in pulls:
            v = np.asarray(getattr(r, k))[i]
            v = v[j] if v.ndim else v
            pulls[k].append((p[k] - float(v)) / p[k + "_err"])
    for k, z in pulls.items():
        z = np.asarray(z)
        # honest DSMC errors (short runs, 6000 steps): most points within 3σ; see docs/kinetic.md §8
        assert np.mean(np.abs(z) < 3) >= 0.75, (k, z)


def test_wall_asymmetry_leaves_the_bulk_relations():
    # hot upper wall: the temperature maximum moves towards it or out of the channel
    d = kinetic.Discretisation(cells=80, vx=40, vy=32, cluster=6.0)
    sym = kinetic.solve_couette(alpha=0.5, wall_speed=[16.0, 24.0], length=8.0, mass_ratio=2.0, discretisation=d,
                                error_estimate=False)
    hot = kinetic.solve_couette(alpha=0.5, wall_speed=[16.0, 24.0], length=8.0, mass_ratio=2.0,
                                wall_temperature_upper=4.0, discretisation=d, error_estimate=False)
    for r in (sym, hot):
        g = np.asarray(jc.solve_gas(jnp.asarray(r.a), alpha=0.5).gamma)
        i = np.asarray(jc.solve_impurity(jnp.asarray(r.a), alpha=0.5, mass_ratio=2.0).chi)
        # γ(a) and χ(a) of the finite channel are those of the bulk theory to the finite-channel
        # deviation (a few per cent at length 8), whatever the walls
        np.testing.assert_array_less(np.abs(r.gamma / g - 1), 0.05)
        np.testing.assert_array_less(np.abs(r.chi / i - 1), 0.04)
    codes = [int(c) for c in hot.couette_class()]
    assert all(c in (0, 1) for c in codes)


def test_custom_model_and_presets():
    # a CustomModel with the "gk" laws is "gk" (its own compiled program: custom laws are static);
    # "viscosity" runs in gk's program (rho is data) and heats more at the same wall speed
    from jaxcouette.models import GK

    custom = jc.CustomModel("gk-copy", lambda a: GK.z(a), lambda chi, **kw: GK.rates(chi, **kw))
    d = kinetic.Discretisation(cells=24, vx=32, vy=12, tol=1e-12, fast_compile=True)
    kw = dict(alpha=0.5, wall_speed=20.0, length=8.0, mass_ratio=[2.0, 1.0], discretisation=d, error_estimate=False)
    gk = kinetic.solve_couette(**kw)
    cu = kinetic.solve_couette(model=custom, **kw)
    for k in ("a", "gamma", "eta"):
        assert abs(getattr(cu, k) / getattr(gk, k) - 1) < 1e-10
    np.testing.assert_allclose(cu.chi, gk.chi, rtol=1e-10)
    vi = kinetic.solve_couette(model="viscosity", **kw)
    assert vi.system.model == "viscosity" and abs(vi.chi[1] - 1) < 1e-12
    assert not np.isclose(vi.gamma, gk.gamma)
